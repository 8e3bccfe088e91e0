//! Calibration probe: a 4 cm cut wall with and without cohesion; prints how far its top edge
//! moves and how long it takes. `cargo run --release -p sandservo-sim --example calibrate`.

use sandservo_scenes::{InitialSand, MaterialSpec, RegionM};
use sandservo_sim::{SandMaterial, SandWorld, SandboxView, SimConfig, ToolLimits, ToolShape, init};
use std::time::Instant;

fn front_x(w: &SandWorld, z_min: f32) -> f32 {
    let mut xs: Vec<f32> = w
        .grain_centers_m()
        .iter()
        .filter(|c| c[2] > z_min)
        .map(|c| c[0])
        .collect();
    xs.sort_by(f32::total_cmp);
    xs.get(xs.len().saturating_sub(1 + xs.len() / 50))
        .copied()
        .unwrap_or(f32::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let bond: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    for cohesion in [true, false] {
        let fr: f64 = std::env::var("FRICTION")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(MaterialSpec::default().friction);
        let spec = MaterialSpec {
            cohesion,
            bond_number: bond,
            friction: fr,
            ..MaterialSpec::default()
        };
        let material = SandMaterial::from_spec(&spec)?;
        let initial = InitialSand::FlatBed {
            region: RegionM {
                x_m: [-0.08, 0.03],
                y_m: [-0.03, 0.03],
            },
            height_m: 0.04,
        };
        let centers = init::grain_centers(&initial, material.grain_radius_m, [0.16, 0.06], 5);
        let sandbox = SandboxView {
            inner_size_m: [0.16, 0.06],
            wall_height_m: 0.06,
            wall_thickness_m: 0.01,
        };
        let env = |k: &str, d: f64| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let mut config = SimConfig {
            all_dynamic: true,
            ..SimConfig::default()
        };
        config.contact_natural_frequency_hz = env("FREQ", config.contact_natural_frequency_hz);
        config.contact_damping_ratio = env("DAMP", config.contact_damping_ratio);
        config.solver_iterations = env("ITERS", config.solver_iterations as f64) as usize;
        config.dt_s = 1.0 / env("HZ", 1.0 / config.dt_s);
        let mut w = SandWorld::from_parts(
            material,
            config,
            sandbox,
            0.0,
            &centers,
            5,
            ToolShape::default(),
            ToolLimits::default(),
            [0.06, 0.0, 0.1],
        )?;
        let t0 = Instant::now();
        w.settle(0.5, 1.5)?;
        let cut = w.cut_region([0.0, 0.08], [-0.03, 0.03]);
        println!(
            "  settled, cut {cut} grains, zmax {:.4}",
            w.grain_centers_m()
                .iter()
                .map(|c| c[2])
                .fold(0.0f32, f32::max)
        );
        let before = front_x(&w, 0.03);
        for k in 0..10 {
            w.step_for(0.05);
            let zs: Vec<f32> = w.grain_centers_m().iter().map(|c| c[2]).collect();
            let zmax = zs.iter().cloned().fold(0.0f32, f32::max);
            let zmean = zs.iter().sum::<f32>() / zs.len() as f32;
            let xmax = w
                .grain_centers_m()
                .iter()
                .map(|c| c[0])
                .fold(-1.0f32, f32::max);
            if std::env::var("DBG").is_ok() {
                println!(
                    "  t={:.2} zmax={zmax:.4} zmean={zmean:.4} xmax={xmax:.4}",
                    0.05 * (k + 1) as f32
                );
            }
        }
        w.step_for(1.5);
        let after = front_x(&w, 0.03);
        let foot = front_x(&w, 0.0);
        println!(
            "cohesion={cohesion} bo={bond} grains={} top edge {before:.4} -> {after:.4} (moved {:.1} mm), foot x {foot:.4}, lost {}, {:.1} s wall, {:.2} ms/step",
            w.grain_count(),
            (after - before).abs() * 1000.0,
            w.grains_accounting().lost,
            t0.elapsed().as_secs_f64(),
            t0.elapsed().as_secs_f64() * 1000.0 / w.stats().physics_steps as f64
        );
    }
    Ok(())
}
