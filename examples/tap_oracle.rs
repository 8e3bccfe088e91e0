//! What tapping could do with depth feedback (the paper, Sect. 8.2: "the best feedback would
//! rather be a point cloud"): `cargo run --release --example tap_oracle
//! [SCENE] [SEED] [TAPS]` makes the scene's desired state, then taps its initial state
//! greedily on the ground truth: each tap goes where the true heightmap stands highest above
//! the desired one under the tool's tip (the sum of the squared excess over its contact face),
//! as the scene's scripted tap (to the robot's `z*`), for the scene's budget unless `TAPS` is
//! given. It prints the heightmap RMS error to the desired state after each tap, in 2 mm cells
//! and at the shape scale, as `truth.json` measures them.
//!
//! Two sets of candidate points: the centres of `Ĩ`'s cells (the controller's own grid,
//! `resample_for_tap` with the default `tap` parameters: what eq. 13 can name, so this is eq. 13
//! with the height error in place of the image difference) and a 10 px grid (finer aim), each
//! clipped as the controller clips a tap (`Action::clipped`: the workspace, the image margin)
//! and imaged at `z*`. It is a baseline, not a bound: a greedy choice, one tap ahead.

use image::GrayImage;
use sandservo::controller::Params;
use sandservo::controller::policy::clip_point_px;
use sandservo::controller::vision::{Workspace, resample_for_tap};
use sandservo::scenes::{Scene, ScriptedAction};
use sandservo::sim::camera::Camera;
use sandservo::sim::scenario::{TRUTH_CELL_M, TRUTH_SHAPE_WINDOW_M, apply_scripted_target};
use sandservo::sim::script::{ScriptParams, run_action};
use sandservo::sim::{Heightmap, SandWorld, SimConfig};

/// Spacing of the fine grid of candidate tap pixels, px.
const FINE_GRID_PX: f64 = 10.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("tap_3", String::as_str);
    let mut scene = Scene::load(name)?;
    if let Some(seed) = args.get(1) {
        scene.seed = seed.parse()?;
    }
    let taps: usize = match args.get(2) {
        Some(n) => n.parse()?,
        None => scene.protocol.max_iterations as usize,
    };
    let camera = Camera::from_spec(&scene.camera)?;
    let params = ScriptParams::from_robot(&scene.robot);
    let z_star = params.tap_height_m;
    let controller = Params::default();
    let workspace = Workspace::polygon(scene.workspace_px.clone())?;
    let size = [camera.width_px(), camera.height_px()];

    let mut world = SandWorld::with_config(&scene, SimConfig::default())?;
    let start = world.snapshot_bytes()?;
    apply_scripted_target(&mut world, &scene)?;
    let desired = world.heightmap(TRUTH_CELL_M);
    let desired_shape = desired.box_mean(TRUTH_SHAPE_WINDOW_M);

    // A candidate pixel as the controller would tap it, on the plane of the tool's contact, `z*`.
    let to_world = |p: [f64; 2]| -> Option<[f64; 2]> {
        let [u, v] = clip_point_px(p, &workspace, size, controller.servo.image_margin_px);
        camera
            .unproject_to_plane(u, v, z_star)
            .map(|w| [w[0], w[1]])
    };
    let grid = resample_for_tap(&GrayImage::new(size[0], size[1]), &controller.tap)?;
    let cells: Vec<[f64; 2]> = (0..grid.rows)
        .flat_map(|j| (0..grid.cols).map(move |i| (i, j)))
        .filter_map(|(i, j)| to_world(grid.cell_center_px(i, j)))
        .collect();
    let (w, h) = (f64::from(size[0]), f64::from(size[1]));
    let fine: Vec<[f64; 2]> = (0..=(h / FINE_GRID_PX) as usize)
        .flat_map(|j| (0..=(w / FINE_GRID_PX) as usize).map(move |i| (i, j)))
        .filter_map(|(i, j)| to_world([i as f64 * FINE_GRID_PX, j as f64 * FINE_GRID_PX]))
        .collect();
    let half = world.tool_shape().tip_half_extents_m;
    println!(
        "{name}, seed {}: {taps} taps to z* = {z_star} m, tip {:.0} x {:.0} mm",
        scene.seed,
        2e3 * half[0],
        2e3 * half[1]
    );
    for (label, candidates) in [("Ĩ's cells", &cells), ("10 px grid", &fine)] {
        world.restore_bytes(&start)?;
        let report = |w: &SandWorld| -> (f64, f64) {
            let now = w.heightmap(TRUTH_CELL_M);
            let fine = now.rms_difference_m(&desired).unwrap_or(f64::NAN);
            let shape = now
                .box_mean(TRUTH_SHAPE_WINDOW_M)
                .rms_difference_m(&desired_shape)
                .unwrap_or(f64::NAN);
            (fine * 1e3, shape * 1e3)
        };
        let first = report(&world);
        let mut line = Vec::new();
        for _ in 0..taps {
            let excess = squared_excess(&world.heightmap(TRUTH_CELL_M), &desired);
            // Every candidate's window lies inside the grid, so ranking by the mean over the
            // tip's cells ranks by their sum.
            let best = candidates
                .iter()
                .map(|&c| {
                    let x = [c[0] - half[0], c[0] + half[0]];
                    let y = [c[1] - half[1], c[1] + half[1]];
                    (c, excess.mean_in(x, y))
                })
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((at_m, _)) = best else { break };
            run_action(
                &mut world,
                &ScriptedAction::Tap {
                    at_m,
                    bottom_z_m: None,
                },
                &params,
            )?;
            let (f, s) = report(&world);
            line.push(format!("{f:.2}/{s:.2}"));
        }
        let last = report(&world);
        println!(
            "  {label}: 2 mm {:.2} -> {:.2} mm ({:.0} % removed), 10 mm {:.2} -> {:.2} mm ({:.0} %)",
            first.0,
            last.0,
            100.0 * (1.0 - last.0 / first.0),
            first.1,
            last.1,
            100.0 * (1.0 - last.1 / first.1)
        );
        println!("    per tap (2 mm / 10 mm): {}", line.join(" "));
    }
    Ok(())
}

/// The squared height of `now` above `desired` in each cell (0 where it is not above), m².
fn squared_excess(now: &Heightmap, desired: &Heightmap) -> Heightmap {
    let mut out = now.clone();
    for (h, d) in out.height_m.iter_mut().zip(&desired.height_m) {
        *h = (*h - d).max(0.0).powi(2);
    }
    out
}
