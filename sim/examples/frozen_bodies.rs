//! Does Rapier's step get slower with the frozen grains kept in its sets? `cargo run --release
//! -p sandservo-sim --example frozen_bodies` steps 700 dynamic grains at rest on a floor (the
//! loop's mean dynamic count on push_c) beside 0 to 11,000 fixed grains with disabled
//! colliders (how the activity window keeps a frozen grain outside its collider shell), with
//! the simulator's solver settings, and prints the median step time of each over seven interleaved trials.
//! Pure Rapier: no cohesion, no window, no tool.

use rapier3d::prelude::*;
use std::time::Instant;

/// Grain radius, metres (the letters' material).
const RADIUS_M: f32 = 0.003;

fn world(frozen: usize) -> PhysicsWorld {
    let r = RADIUS_M;
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    let ip = &mut w.integration_parameters;
    // As `SimConfig::default()`.
    ip.dt = 1.0 / 120.0;
    ip.num_solver_iterations = 6;
    ip.length_unit = 2.0 * r;
    ip.contact_softness = SpringCoefficients::new(480.0, 10.0);
    let floor = w.insert_body(RigidBodyBuilder::fixed());
    let slab = ColliderBuilder::cuboid(1.0, 1.0, 0.01).translation(Vector::new(0.0, 0.0, -0.01));
    w.colliders.insert_with_parent(slab, floor, &mut w.bodies);
    // 700 dynamic grains: a 14 x 10 x 5 block.
    for i in 0..14 {
        for j in 0..10 {
            for k in 0..5 {
                let p = Vector::new(
                    i as f32 * 2.0 * r,
                    j as f32 * 2.0 * r,
                    r + k as f32 * 2.0 * r,
                );
                let body = RigidBodyBuilder::dynamic()
                    .translation(p)
                    .lock_rotations()
                    .can_sleep(false);
                w.insert(body, ColliderBuilder::ball(r).density(1600.0).friction(0.6));
            }
        }
    }
    // Frozen grains away from the block, in rows of 100.
    for f in 0..frozen {
        let p = Vector::new(
            0.3 + (f % 100) as f32 * 2.0 * r,
            (f / 100) as f32 * 2.0 * r,
            r,
        );
        let (_, collider) = w.insert(
            RigidBodyBuilder::fixed().translation(p),
            ColliderBuilder::ball(r),
        );
        if let Some(c) = w.colliders.get_mut(collider) {
            c.set_enabled(false);
        }
    }
    w
}

fn main() {
    const FROZEN: [usize; 4] = [0, 2_000, 6_000, 11_000];
    const TRIALS: usize = 7;
    // Trials interleave the sizes, so that the machine's drift spreads over all of them.
    let mut ms = vec![Vec::new(); FROZEN.len()];
    for _ in 0..TRIALS {
        for (i, &frozen) in FROZEN.iter().enumerate() {
            let mut w = world(frozen);
            for _ in 0..60 {
                w.step();
            }
            let steps = 240;
            let t = Instant::now();
            for _ in 0..steps {
                w.step();
            }
            ms[i].push(t.elapsed().as_secs_f64() * 1e3 / f64::from(steps));
        }
    }
    for (trials, frozen) in ms.iter_mut().zip(FROZEN) {
        trials.sort_by(f64::total_cmp);
        println!(
            "700 dynamic grains, {frozen:>6} frozen: {:.2} ms/step (median of {TRIALS}; {:.2}-{:.2})",
            trials[TRIALS / 2],
            trials[0],
            trials[TRIALS - 1]
        );
    }
}
