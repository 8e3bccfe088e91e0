//! Simulator speed and memory (issue 3), on the full-size pushing scene `push_c` (~11.7k grains):
//! - `push_contact_0.25s/{window,all_dynamic}`: 0.25 s of simulated pushing in contact with the
//!   sand; simulated seconds per wall second = 0.25 / time;
//! - `full_push_action/window`: one whole scripted push (lift, travel, descend, push 12 cm,
//!   lift, settle) with the activity window;
//! - peak resident memory after building 10k- and 40k-grain worlds, printed once.
//!
//! Run: `cargo bench --bench sim`.

use criterion::{Criterion, criterion_group, criterion_main};
use sandservo::scenes::{InitialSand, RegionM, Scene, ScriptedAction};
use sandservo::sim::script::{ScriptParams, move_to, run_action};
use sandservo::sim::{SandWorld, SimConfig};
use std::time::Duration;

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn bench_sim(c: &mut Criterion) {
    let scene = Scene::builtin("push_c").expect("built-in scene");
    let mut base = SandWorld::from_scene(&scene).expect("push_c builds");
    eprintln!(
        "push_c: {} grains, peak RSS after build {:.0} MiB",
        base.grain_count(),
        peak_rss_mib()
    );
    let params = ScriptParams::from_robot(&scene.robot);
    // Park the tool just outside the contour (the bed's straight right edge), at push height,
    // ready to push along -x.
    let edge_m = scene.initial.region().x_m[1];
    let start = base.snapshot_bytes().expect("snapshot");
    let mut ready = base;
    move_to(
        &mut ready,
        [edge_m + 0.03, 0.0, params.travel_height_m],
        0.1,
        0.1,
        10.0,
    )
    .expect("travel");
    move_to(
        &mut ready,
        [edge_m + 0.03, 0.0, params.push_height_m],
        0.1,
        0.1,
        10.0,
    )
    .expect("descend");
    move_to(
        &mut ready,
        [edge_m - 0.005, 0.0, params.push_height_m],
        0.05,
        0.05,
        10.0,
    )
    .expect("contact");
    let snapshot = ready.snapshot_bytes().expect("snapshot");

    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    let mut w = ready;
    for (name, all_dynamic) in [("window", false), ("all_dynamic", true)] {
        w.set_config(SimConfig {
            all_dynamic,
            ..SimConfig::default()
        })
        .expect("valid config");
        group.bench_function(format!("push_contact_0.25s/{name}"), |b| {
            b.iter(|| {
                w.restore_bytes(&snapshot).expect("restore");
                // 12.5 mm along -x at 5 cm/s: 0.25 s in contact.
                move_to(
                    &mut w,
                    [edge_m - 0.0175, 0.0, params.push_height_m],
                    0.05,
                    0.05,
                    5.0,
                )
                .expect("push");
            })
        });
    }
    w.set_config(SimConfig::default()).expect("valid config");
    // A 12 cm push from 6 cm outside the contour.
    let push = ScriptedAction::Push {
        from_m: [edge_m + 0.06, 0.05],
        to_m: [edge_m - 0.06, 0.05],
        yaw_rad: 0.0,
    };
    group.bench_function("full_push_action/window", |b| {
        b.iter(|| {
            w.restore_bytes(&start).expect("restore");
            run_action(&mut w, &push, &params).expect("push");
        })
    });
    group.finish();

    // Peak memory with 40k grains: the same bed, four times the area.
    let mut big = scene.clone();
    big.sandbox.inner_size_m = [0.92, 0.72];
    big.initial = InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.46, 0.06],
            y_m: [-0.36, 0.36],
        },
        height_m: 0.022,
        surface: None,
    };
    let config = SimConfig {
        settle_time_s: 0.05,
        ..SimConfig::default()
    };
    let w40 = SandWorld::with_config(&big, config).expect("40k world builds");
    eprintln!(
        "40k-grain bed: {} grains, peak RSS {:.0} MiB",
        w40.grain_count(),
        peak_rss_mib()
    );
}

criterion_group!(benches, bench_sim);
criterion_main!(benches);
