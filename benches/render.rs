//! Milliseconds per 640 x 480 RGB + depth frame, read back to the CPU, for 10k grains of
//! r = 2.5 mm in 4 hexagonal layers (issue 4; target <= 20 ms on lavapipe, 2 cores):
//! - `full_frame_10k`: the sand changed (every grain re-splatted, relief and lighting redone),
//!   as while the tool pushes;
//! - `tool_only_10k`: only the tool moved (the lit sand layer is reused), as while the tool
//!   travels in free air;
//! - `push_frame_10k/{incremental,whole}`: a push-like change (the grains in a 2.4 x 2 cm
//!   band ahead of the tool shoved 2 mm per frame), re-rendering only the rectangles the
//!   moved grains can change (the default) or the whole layer; `push_frame_10k/colour_only`
//!   is the incremental frame without the depth readback, as the simulated camera takes it.
//!
//! Prints the adapter and a plain median over 60 frames of each, besides criterion's output.
//! `SANDSERVO_WGPU_FALLBACK=1` forces lavapipe where a GPU exists.

use criterion::{Criterion, criterion_group, criterion_main};
use sandservo::scenes::CameraSpec;
use sandservo::sim::camera::Camera;
use sandservo::sim::render::fixtures::{GrainSet, default_sandbox, scene_view, tool_at};
use sandservo::sim::render::{RenderConfig, Renderer};
use std::hint::black_box;
use std::time::Instant;

/// 10k grains: 4 layers of ~2,500 over 0.26 x 0.22 m, jittered like settled sand.
fn bed() -> GrainSet {
    GrainSet::new(0.0025).hex_bed([-0.19, 0.07], [-0.108, 0.108], 4, 0.3, 1)
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn render(c: &mut Criterion) {
    let camera = match Camera::from_spec(&CameraSpec::default()) {
        Ok(cam) => cam,
        Err(e) => {
            eprintln!("render bench: {e}");
            return;
        }
    };
    let mut renderer = match Renderer::new(&camera, RenderConfig::default()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("render bench: skipped: {e}");
            return;
        }
    };
    let grains = bed();
    let tool_at_step = |k: usize| tool_at([0.12 - 0.0005 * (k % 100) as f32, 0.02, 0.07], 0.0);
    eprintln!(
        "render bench: adapter {}, {} grains r = 2.5 mm, {} x {} px",
        renderer.adapter(),
        grains.centers_m.len(),
        camera.width_px(),
        camera.height_px()
    );

    // Plain medians first (what the issue asks for), then criterion's statistics.
    let frame = |k: usize, full: bool, r: &mut Renderer| {
        if full {
            r.invalidate_sand();
        }
        let t = Instant::now();
        let f = r.render(&scene_view(&grains, default_sandbox(), tool_at_step(k)));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        black_box(f.map(|f| f.rgb.len()).unwrap_or(0));
        ms
    };
    for _ in 0..5 {
        frame(0, true, &mut renderer);
    }
    let full: Vec<f64> = (0..60).map(|k| frame(k, true, &mut renderer)).collect();
    let splat = renderer.last_stats();
    let tool_only: Vec<f64> = (0..60).map(|k| frame(k, false, &mut renderer)).collect();
    eprintln!(
        "render bench: median full frame {:.1} ms (grains drawn {} of {}, splat {:.1} ms), \
         tool only {:.1} ms",
        median_ms(full),
        splat.grains_drawn,
        splat.grains_total,
        splat.splat_ms,
        median_ms(tool_only)
    );

    // Push-like frames: a band of grains ahead of a tool travelling along -x moves each frame.
    let whole_config = RenderConfig {
        incremental_sand: false,
        ..RenderConfig::default()
    };
    let mut whole = match Renderer::new(&camera, whole_config) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("render bench: skipped: {e}");
            return;
        }
    };
    let mut pushed = grains.clone();
    let mut push_step = 0usize;
    let mut push_frame = |r: &mut Renderer, colour_only: bool, pushed: &mut GrainSet| {
        // The tool sweeps 0.06 -> -0.06 m over 60 frames, then starts over on a fresh bed (that
        // one frame re-renders the whole layer).
        let x = 0.06 - 0.002 * (push_step % 60) as f32;
        if push_step.is_multiple_of(60) {
            pushed.clone_from(&grains);
        }
        push_step += 1;
        for c in &mut pushed.centers_m {
            if c[0] < x && c[0] > x - 0.02 && c[1].abs() < 0.012 {
                c[0] -= 0.002;
            }
        }
        let view = scene_view(
            pushed,
            default_sandbox(),
            tool_at([x + 0.012, 0.0, 0.01], 0.0),
        );
        let t = Instant::now();
        if colour_only {
            black_box(r.render_colour(&view).map(|f| f.len()).unwrap_or(0));
        } else {
            black_box(r.render(&view).map(|f| f.rgb.len()).unwrap_or(0));
        }
        (t.elapsed().as_secs_f64() * 1e3, r.last_stats().sand_pixels)
    };
    let mut run_push = |r: &mut Renderer, colour_only: bool| {
        let mut p = pushed.clone();
        let samples: Vec<(f64, usize)> = (0..120)
            .map(|_| push_frame(r, colour_only, &mut p))
            .collect();
        let ms = median_ms(samples.iter().map(|s| s.0).collect());
        let px = median_ms(samples.iter().map(|s| s.1 as f64).collect());
        (ms, px)
    };
    let (inc_ms, inc_px) = run_push(&mut renderer, false);
    let (whole_ms, _) = run_push(&mut whole, false);
    let (colour_ms, _) = run_push(&mut renderer, true);
    eprintln!(
        "render bench: push frames, median: incremental {inc_ms:.1} ms ({:.0} % of the pixels \
         re-lit), whole {whole_ms:.1} ms ({:.1}x), incremental colour only {colour_ms:.1} ms",
        100.0 * inc_px / f64::from(camera.width_px() * camera.height_px()),
        whole_ms / inc_ms
    );
    pushed = grains.clone();

    let mut group = c.benchmark_group("render");
    group.sample_size(30);
    let mut k = 0usize;
    group.bench_function("full_frame_10k", |b| {
        b.iter(|| {
            k += 1;
            renderer.invalidate_sand();
            black_box(
                renderer
                    .render(&scene_view(&grains, default_sandbox(), tool_at_step(k)))
                    .ok(),
            );
        })
    });
    group.bench_function("tool_only_10k", |b| {
        b.iter(|| {
            k += 1;
            black_box(
                renderer
                    .render(&scene_view(&grains, default_sandbox(), tool_at_step(k)))
                    .ok(),
            );
        })
    });
    group.bench_function("push_frame_10k/incremental", |b| {
        b.iter(|| push_frame(&mut renderer, false, &mut pushed))
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
