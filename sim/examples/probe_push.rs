//! Probe: the sand front along a push on a scene, before and after its first scripted action.
//! `cargo run --release -p sandservo-sim --example probe_push [SCENE] [all_dynamic]`.

use sandservo_scenes::{Scene, Target};
use sandservo_sim::script::{ScriptParams, run_action};
use sandservo_sim::{SandWorld, SimConfig};

fn front(w: &SandWorld, y: f64) -> f64 {
    let hm = w.heightmap(0.002);
    let j = ((y - hm.origin_m[1]) / hm.cell_m) as usize;
    (0..hm.nx)
        .filter(|&i| hm.height_m[j * hm.nx + i] > 0.004)
        .map(|i| hm.cell_center_m(i, j)[0])
        .fold(f64::MIN, f64::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "push_c".into());
    let all_dynamic = std::env::args().nth(2).is_some();
    let scene = Scene::load(&name)?;
    let mut w = SandWorld::with_config(
        &scene,
        SimConfig {
            all_dynamic,
            ..SimConfig::default()
        },
    )?;
    let Target::Scripted { actions } = &scene.target else {
        return Ok(());
    };
    let a = actions[0];
    let y = match a {
        sandservo_scenes::ScriptedAction::Push { from_m, .. } => from_m[1],
        _ => 0.0,
    };
    println!("front at y={y}: {:.4}", front(&w, y));
    run_action(&mut w, &a, &ScriptParams::from_robot(&scene.robot))?;
    println!(
        "after {a:?}: front {:.4}, max height {:.4}",
        front(&w, y),
        w.heightmap(0.002)
            .height_m
            .iter()
            .cloned()
            .fold(0.0, f64::max)
    );
    Ok(())
}
