//! Where a scene's set-up time goes: `cargo run --release -p sandservo-sim --example
//! setup_split [SCENE...]` prints, per scene, the wall time of building the grains, settling
//! them, and each scripted action of the desired shape.

use sandservo_scenes::{Scene, Target};
use sandservo_sim::script::{ScriptParams, run_action};
use sandservo_sim::{SandWorld, SimConfig};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        names.push("push_c".into());
    }
    for name in names {
        let scene = Scene::load(&name)?;
        let t = Instant::now();
        let mut w = SandWorld::unsettled(&scene, SimConfig::default())?;
        let build = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let settle = w.config().settle_time_s;
        w.settle(settle, settle)?;
        let settled = t.elapsed().as_secs_f64();
        let params = ScriptParams::from_robot(&scene.robot);
        let mut actions = Vec::new();
        if let Target::Scripted { actions: list } = &scene.target {
            for a in list {
                let t = Instant::now();
                let sim0 = w.time_s();
                run_action(&mut w, a, &params)?;
                actions.push((t.elapsed().as_secs_f64(), w.time_s() - sim0));
            }
        }
        let total: f64 = actions.iter().map(|a| a.0).sum();
        let sim: f64 = actions.iter().map(|a| a.1).sum();
        println!(
            "{name}: {} grains; build {build:.1} s, settle {settled:.1} s, {} scripted actions {total:.1} s wall for {sim:.1} s simulated",
            w.grain_count(),
            actions.len()
        );
        let per: Vec<String> = actions
            .iter()
            .map(|a| format!("{:.1}/{:.1}", a.0, a.1))
            .collect();
        println!("  per action wall/sim s: {}", per.join(" "));
    }
    Ok(())
}
