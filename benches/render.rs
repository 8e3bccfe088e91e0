//! Milliseconds per 640 x 480 RGB + depth frame, read back to the CPU, for 10k grains of
//! r = 2.5 mm in 4 hexagonal layers (issue 4; target <= 20 ms on lavapipe, 2 cores):
//! - `full_frame_10k`: the sand changed (every grain re-splatted, relief and lighting redone),
//!   as while the tool pushes;
//! - `tool_only_10k`: only the tool moved (the lit sand layer is reused), as while the tool
//!   travels in free air.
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
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
