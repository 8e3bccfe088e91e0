//! Wall time per iteration of the closed loop (target <= 2.5 s on one core on `push_c`):
//! observe (settle, wait for a frame, features and `e_k`), decide (selection and policy),
//! execute (IBVS over the legs), on full-size pushing scenes, with its split between physics,
//! rendering and vision, the grain count and the peak memory.
//!
//! Each scene is prepared once (settling and the scripted desired state, not timed), then the
//! maximum push strategy runs `ITERATIONS` actions under the budget rule (a fixed number of
//! iterations, whatever `e_k` does), recording nothing to disk. Prints the median of each
//! part over the iterations, then each iteration and each leg type.
//!
//! Scenes: `SANDSERVO_BENCH_SCENES` (comma-separated built-in names or TOML files; default
//! `push_c`). Peak memory is the process's peak resident set (`VmHWM`), reset before each
//! scene (Linux `clear_refs`), so it covers that scene's preparation and loop.
//!
//! Run: `cargo bench --bench shaping`; on one core: `taskset -c 0 cargo bench --bench shaping`
//! (rayon then runs one thread; lavapipe's threads share the core).

use sandservo::controller::Params;
use sandservo::controller::plant::sim::{SimPlant, SimPlantConfig};
use sandservo::controller::shaping::{NullRecorder, RunOptions, Shaper};
use sandservo::scenes::{PushStrategy, Scene, TerminationRule};
use sandservo::sim::render::{RenderConfig, RenderError};
use sandservo::sim::scenario;
use sandservo::sim::{SimConfig, SimError};
use std::collections::BTreeMap;
use std::time::Instant;

/// Actions timed.
const ITERATIONS: u32 = 6;

/// Scenes to bench, comma-separated.
const ENV_SCENES: &str = "SANDSERVO_BENCH_SCENES";

fn main() {
    let names = std::env::var(ENV_SCENES).unwrap_or_else(|_| "push_c".into());
    let mut failed = false;
    for name in names.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        if let Err(e) = run(name) {
            eprintln!("shaping bench: {name}: {e}");
            failed = true;
        }
    }
    // A bench that fails says so in its exit status.
    if failed {
        std::process::exit(1);
    }
}

/// The process's peak resident set so far, MiB (`None` off Linux).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Resets the peak resident set to the current one (Linux; ignored elsewhere).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn run(name: &str) -> Result<(), Box<dyn std::error::Error>> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let scene = Scene::load(name)?;
    reset_peak_rss();
    let t = Instant::now();
    let prepared = match scenario::prepare(&scene, SimConfig::default(), RenderConfig::default()) {
        Ok(p) => p,
        // Without a wgpu adapter there is nothing to time: say so and skip.
        Err(e @ SimError::Render(RenderError::NoAdapter { .. })) => {
            eprintln!("shaping bench: skipped: {e}");
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    let grains = prepared.world.grain_count();
    let adapter = prepared.renderer.adapter().to_string();
    let setup_s = t.elapsed().as_secs_f64();
    let (mut plant, desired) =
        SimPlant::from_scenario(prepared, &scene, SimPlantConfig::default())?;
    let options = RunOptions {
        strategy: Some(PushStrategy::Max),
        max_iterations: Some(ITERATIONS),
        termination: Some(TerminationRule::Budget),
        ..RunOptions::default()
    };
    let mut shaper = Shaper::from_scene(&scene, Params::default(), &options)?;
    let stats0 = plant.world().stats();
    let summary = shaper.run(&mut plant, &desired, &mut NullRecorder)?;
    let stats = plant.world().stats();
    let split = summary
        .wall_split()
        .ok_or("no iteration executed an action")?;
    println!(
        "shaping bench: {}, {grains} grains, {threads} core(s) available, adapter {adapter}; \
         setup {setup_s:.1} s (not timed below)",
        scene.name
    );
    println!("per iteration, median of {}: {split}", split.iterations);
    let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2} s"));
    let n = f64::from(ITERATIONS);
    let steps = stats.physics_steps - stats0.physics_steps;
    println!(
        "physics per iteration: Rapier {:.2} s, cohesion {:.2} s, activity window {:.2} s, \
         pressing loose sand {:.3} s; {:.0} physics steps (mean {:.0} dynamic grains) and {:.0} \
         kinematic steps",
        (stats.rapier_wall_s - stats0.rapier_wall_s) / n,
        (stats.cohesion_wall_s - stats0.cohesion_wall_s) / n,
        (stats.activity_wall_s - stats0.activity_wall_s) / n,
        (stats.press_wall_s - stats0.press_wall_s) / n,
        steps as f64 / n,
        (stats.dynamic_grain_steps - stats0.dynamic_grain_steps) as f64 / steps.max(1) as f64,
        (stats.kinematic_steps - stats0.kinematic_steps) as f64 / n
    );
    println!(
        "Rapier's split: {}",
        stats.rapier_stages.since(&stats0.rapier_stages).shares()
    );
    let mut legs: BTreeMap<String, [f64; 5]> = BTreeMap::new();
    let mut acted = 0;
    for it in summary.iterations.iter() {
        let Some(exec) = &it.execution else { continue };
        acted += 1;
        let w = &it.wall;
        let [frames, sand_frames] = w.frames.unwrap_or([0, 0]);
        println!(
            "  k = {}: {:.2} s (observe {:.3}, decide {:.3}, execute {:.2}); physics {}, \
             rendering {} ({frames} frames, {sand_frames} redrawing sand), vision {:.3} s; \
             {:.2} s simulated",
            it.k,
            w.total_s(),
            w.observe_s,
            w.decide_s,
            w.execute_s,
            opt(w.physics_s),
            opt(w.render_s),
            w.vision_s,
            it.sim_end_s - it.sim_start_s
        );
        for leg in &exec.legs {
            let e = legs.entry(leg.name.to_string()).or_default();
            e[0] += leg.end_s - leg.start_s;
            e[1] += leg.wall_s;
            e[2] += leg.physics_s.unwrap_or(0.0);
            e[3] += leg.render_s.unwrap_or(0.0);
            e[4] += 1.0;
        }
    }
    println!("per leg, mean per iteration over {acted} iterations:");
    for (name, e) in legs {
        let n = f64::from(acted.max(1));
        println!(
            "  {name:<18} simulated {:.2} s, wall {:.2} s (physics {:.2}, rendering {:.2})",
            e[0] / n,
            e[1] / n,
            e[2] / n,
            e[3] / n
        );
    }
    let errors: Vec<String> = summary.errors.iter().map(|e| format!("{e:.3}")).collect();
    println!("e_k: {}", errors.join(" "));
    let peak = peak_rss_mib().map_or("-".into(), |m| format!("{m:.0} MiB"));
    println!("peak memory (set-up and loop): {peak}");
    Ok(())
}
