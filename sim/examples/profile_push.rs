//! Where a push's wall time goes on a full-size scene: `cargo run --release -p sandservo-sim
//! --example profile_push [SCENE]` prints the split between the activity window, cohesion and
//! Rapier, and the mean dynamic grain count.

use sandservo_scenes::{Scene, ScriptedAction};
use sandservo_sim::SandWorld;
use sandservo_sim::script::{ScriptParams, run_action};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "push_c".into());
    let scene = Scene::load(&name)?;
    let t = Instant::now();
    let mut w = SandWorld::from_scene(&scene)?;
    println!(
        "{name}: {} grains built and settled in {:.1} s",
        w.grain_count(),
        t.elapsed().as_secs_f64()
    );
    let before = w.stats();
    let t = Instant::now();
    let sim0 = w.time_s();
    let push = ScriptedAction::Push {
        from_m: [0.09, 0.05],
        to_m: [-0.03, 0.05],
        yaw_rad: 0.0,
    };
    run_action(&mut w, &push, &ScriptParams::from_robot(&scene.robot))?;
    let wall = t.elapsed().as_secs_f64();
    let s = w.stats();
    let st = s.rapier_stages.since(&before.rapier_stages);
    println!(
        "Rapier's split over the push's {} physics steps: {}",
        st.steps,
        st.shares()
    );
    let steps = s.physics_steps - before.physics_steps;
    println!(
        "push: {wall:.2} s wall for {:.2} s simulated; {steps} physics steps ({:.1} ms/step), {} kinematic; \
         mean dynamic {:.0}; activity {:.2} s, cohesion {:.2} s, rapier {:.2} s",
        w.time_s() - sim0,
        1e3 * (s.rapier_wall_s + s.cohesion_wall_s + s.activity_wall_s
            - before.rapier_wall_s
            - before.cohesion_wall_s
            - before.activity_wall_s)
            / steps.max(1) as f64,
        s.kinematic_steps - before.kinematic_steps,
        (s.dynamic_grain_steps - before.dynamic_grain_steps) as f64 / steps.max(1) as f64,
        s.activity_wall_s - before.activity_wall_s,
        s.cohesion_wall_s - before.cohesion_wall_s,
        s.rapier_wall_s - before.rapier_wall_s,
    );
    // Tool held still in the sand (no window churn) vs the window switched off.
    sandservo_sim::script::move_to(&mut w, [0.02, -0.05, 0.002], 0.05, 0.05, 10.0)?;
    for (label, all) in [
        ("held still, window", false),
        ("held still, all dynamic", true),
    ] {
        w.set_config(sandservo_sim::SimConfig {
            all_dynamic: all,
            ..sandservo_sim::SimConfig::default()
        })?;
        w.step_for(0.1);
        let b = w.stats();
        w.rapier_counters().enable();
        w.step_for(0.01);
        println!("{}", w.rapier_counters());
        w.step_for(0.25);
        let s = w.stats();
        let n = (s.physics_steps - b.physics_steps).max(1) as f64;
        println!(
            "{label}: rapier {:.1} ms/step, cohesion {:.2} ms/step, mean dynamic {:.0}",
            1e3 * (s.rapier_wall_s - b.rapier_wall_s) / n,
            1e3 * (s.cohesion_wall_s - b.cohesion_wall_s) / n,
            (s.dynamic_grain_steps - b.dynamic_grain_steps) as f64 / n
        );
    }
    Ok(())
}
