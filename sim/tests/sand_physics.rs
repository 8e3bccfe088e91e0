//! The simulated kinetic sand behaves like kinetic sand: cohesion holds a cut wall that slumps
//! without it, pushed grooves stay open, a push moves the contour by about the push distance
//! and piles sand ahead of the tool, tapping lowers the sand, and no grain is ever lost or
//! tunnels through the floor, walls or tool.

use sandservo_scenes::{InitialSand, MaterialSpec, Pile, RegionM, ScriptedAction};
use sandservo_sim::script::{ScriptParams, move_to, run_action};
use sandservo_sim::{
    SandMaterial, SandWorld, SandboxView, SimConfig, ToolCommand, ToolShape, init,
};

const BOX: [f64; 2] = [0.16, 0.16];

fn params() -> ScriptParams {
    ScriptParams {
        travel_height_m: 0.07,
        push_height_m: 0.002,
        tap_height_m: 0.008,
        speed_xy_m_per_s: 0.05,
        speed_z_m_per_s: 0.05,
        yaw_rate_rad_per_s: 1.0,
        settle_max_s: 2.0,
    }
}

fn world(initial: &InitialSand, box_m: [f64; 2], cohesion: bool, config: SimConfig) -> SandWorld {
    world_nudged(initial, box_m, cohesion, config, 0.0)
}

/// A settled world; `nudge_m` moves grain 0 along `x` before settling (to probe chaos).
fn world_nudged(
    initial: &InitialSand,
    box_m: [f64; 2],
    cohesion: bool,
    config: SimConfig,
    nudge_m: f64,
) -> SandWorld {
    world_seeded(initial, box_m, cohesion, config, nudge_m, 11)
}

/// A settled world from the packing seed `seed` (see [`world_nudged`]).
fn world_seeded(
    initial: &InitialSand,
    box_m: [f64; 2],
    cohesion: bool,
    config: SimConfig,
    nudge_m: f64,
    seed: u64,
) -> SandWorld {
    let spec = MaterialSpec {
        cohesion,
        ..MaterialSpec::default()
    };
    world_of(initial, box_m, &spec, config, nudge_m, seed)
}

/// A settled world of the material `spec` (see [`world_nudged`]).
fn world_of(
    initial: &InitialSand,
    box_m: [f64; 2],
    spec: &MaterialSpec,
    config: SimConfig,
    nudge_m: f64,
    seed: u64,
) -> SandWorld {
    let material = SandMaterial::from_spec(spec).expect("valid material");
    let mut centers =
        init::grain_centers(initial, None, material.grain_radius_m, box_m, seed).expect("grains");
    centers[0][0] += nudge_m;
    let sandbox = SandboxView {
        inner_size_m: [box_m[0] as f32, box_m[1] as f32],
        wall_height_m: 0.06,
        wall_thickness_m: 0.01,
    };
    let mut w = SandWorld::builder(material, sandbox, &centers)
        .config(config)
        .base_yaw_rad(std::f64::consts::PI)
        .seed(11)
        .tool_start_m([0.05, 0.0, 0.07])
        .build()
        .expect("valid world");
    w.settle(0.5, 1.5).expect("settles");
    w
}

fn bed(height_m: f64) -> InitialSand {
    InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.08, 0.0],
            y_m: [-0.04, 0.04],
        },
        height_m,
        surface: None,
    }
}

fn assert_no_grain_lost(w: &SandWorld) {
    let count = w.grains_accounting();
    assert_eq!(count.lost, 0, "{count:?}");
}

/// The front of the sand (largest `x` of a cell higher than `min_h`) in rows `|y| < half_band`.
fn front_x(w: &SandWorld, min_h: f64, y_band: [f64; 2]) -> f64 {
    let hm = w.heightmap(0.002);
    let mut fronts = Vec::new();
    for j in 0..hm.ny {
        let y = hm.cell_center_m(0, j)[1];
        if y < y_band[0] || y > y_band[1] {
            continue;
        }
        let front = (0..hm.nx)
            .filter(|&i| hm.height_m[j * hm.nx + i] > min_h)
            .map(|i| hm.cell_center_m(i, j)[0])
            .fold(f64::MIN, f64::max);
        fronts.push(front);
    }
    fronts.sort_by(f64::total_cmp);
    fronts[fronts.len() / 2]
}

/// The top edge of a cut wall: median over y of the largest `x` of grains above `z_min`.
fn top_edge_x(w: &SandWorld, z_min: f32) -> f64 {
    let mut by_row: std::collections::BTreeMap<i32, f32> = std::collections::BTreeMap::new();
    for c in w.grain_centers_m() {
        if c[2] > z_min {
            let row = (c[1] / 0.006).floor() as i32;
            let e = by_row.entry(row).or_insert(f32::MIN);
            *e = e.max(c[0]);
        }
    }
    let mut xs: Vec<f32> = by_row.into_values().collect();
    xs.sort_by(f32::total_cmp);
    f64::from(xs[xs.len() / 2])
}

fn cut_wall_slump_mm(cohesion: bool) -> (f64, SandWorld) {
    // A 4 cm bed in a narrow box, settled against a temporary face, then cut at x = 0.
    let initial = InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.08, 0.03],
            y_m: [-0.03, 0.03],
        },
        height_m: 0.04,
        surface: None,
    };
    let mut w = world(
        &initial,
        [0.16, 0.06],
        cohesion,
        SimConfig {
            all_dynamic: true,
            ..SimConfig::default()
        },
    );
    w.cut_region([0.0, 0.08], [-0.03, 0.03]);
    let before = top_edge_x(&w, 0.028);
    w.step_for(2.0);
    let after = top_edge_x(&w, 0.028);
    ((before - after).abs() * 1000.0, w)
}

#[test]
fn cohesion_holds_a_cut_wall_that_slumps_without_it() {
    let (wet_mm, wet) = cut_wall_slump_mm(true);
    let (dry_mm, dry) = cut_wall_slump_mm(false);
    eprintln!("4 cm cut wall, top edge moved in 2 s: cohesive {wet_mm:.1} mm, dry {dry_mm:.1} mm");
    assert!(
        wet_mm < 3.0,
        "cohesive wall must stand: moved {wet_mm:.1} mm"
    );
    assert!(
        dry_mm > 6.0 && dry_mm > 3.0 * wet_mm,
        "dry wall must slump: moved {dry_mm:.1} mm (cohesive {wet_mm:.1} mm)"
    );
    assert_no_grain_lost(&wet);
    assert_no_grain_lost(&dry);
}

#[test]
fn a_pushed_groove_stays_open() {
    // Push the tool 5 cm into the bed: the channel it leaves behind is the groove.
    let mut w = world(&bed(0.02), BOX, true, SimConfig::default());
    run_action(
        &mut w,
        &ScriptedAction::Push {
            from_m: [0.04, 0.0],
            to_m: [-0.05, 0.0],
            yaw_rad: 0.0,
        },
        &params(),
    )
    .expect("push runs");
    let x = -0.01;
    let width = |w: &SandWorld| {
        let hm = w.heightmap(0.002);
        let i = ((x - hm.origin_m[0]) / hm.cell_m) as usize;
        let j0 = hm.ny / 2;
        let low = |j: usize| hm.height_m[j * hm.nx + i] < 0.008;
        assert!(low(j0), "the tool's path is a groove");
        let (mut lo, mut hi) = (j0, j0);
        while lo > 0 && low(lo - 1) {
            lo -= 1;
        }
        while hi + 1 < hm.ny && low(hi + 1) {
            hi += 1;
        }
        (hi - lo + 1) as f64 * hm.cell_m
    };
    let w0 = width(&w);
    w.step_for(2.0);
    let w1 = width(&w);
    eprintln!(
        "groove width {:.1} mm -> {:.1} mm after 2 s",
        w0 * 1e3,
        w1 * 1e3
    );
    assert!(
        w0 > 0.012,
        "groove about a tool wide, got {:.1} mm",
        w0 * 1e3
    );
    assert!((w1 - w0).abs() / w0 < 0.2, "groove closed: {w0} -> {w1}");
    assert_no_grain_lost(&w);
}

#[test]
fn pushing_moves_the_contour_by_the_push_and_piles_sand_ahead() {
    let mut w = world(&bed(0.02), BOX, true, SimConfig::default());
    let band = [-0.006, 0.006];
    let front0 = front_x(&w, 0.004, band);
    assert!(
        front0.abs() < 0.006,
        "straight contour at x = 0, got {front0}"
    );
    let p = params();
    let half = ToolShape::default().tip_half_extents_m;
    // Push the tool's front face 4 cm past the contour.
    let end_x = front0 - 0.04 + half[0];
    move_to(&mut w, [0.05, 0.0, 0.07], 0.05, 0.05, 10.0).expect("travel");
    move_to(&mut w, [0.05, 0.0, p.push_height_m], 0.05, 0.05, 10.0).expect("descend");
    move_to(&mut w, [end_x, 0.0, p.push_height_m], 0.05, 0.05, 20.0).expect("push");
    // No grain inside the tool's tip while it is buried in the sand.
    let tip = w.tool_state().position_m;
    let r = w.material().grain_radius_m;
    for c in w.grain_centers_m() {
        let inside = (f64::from(c[0]) - tip[0]).abs() < half[0] - r * 0.5
            && (f64::from(c[1]) - tip[1]).abs() < half[1] - r * 0.5
            && f64::from(c[2]) - tip[2] < 2.0 * half[2] - r * 0.5
            && f64::from(c[2]) > tip[2];
        assert!(!inside, "grain {c:?} tunnelled into the tool at {tip:?}");
    }
    move_to(&mut w, [end_x, 0.0, 0.07], 0.05, 0.05, 10.0).expect("lift");
    w.settle_local(2.0).expect("comes to rest");
    let front1 = front_x(&w, 0.004, band);
    let moved = front0 - front1;
    eprintln!("contour moved {:.1} mm for a 40 mm push", moved * 1e3);
    assert!(
        (moved - 0.04).abs() < half[1],
        "contour moved {moved} m for a 0.04 m push"
    );
    let hm = w.heightmap(0.002);
    let ahead = (0..hm.nx)
        .map(|i| hm.cell_center_m(i, hm.ny / 2))
        .filter(|c| c[0] < end_x - half[0] && c[0] > end_x - half[0] - 0.02)
        .map(|c| hm.at(c[0], c[1]))
        .fold(0.0, f64::max);
    let far = hm.mean_in([-0.075, -0.065], [-0.03, 0.03]);
    eprintln!(
        "height ahead of the tool {:.1} mm, undisturbed bed {:.1} mm",
        ahead * 1e3,
        far * 1e3
    );
    assert!(ahead > far + 0.003, "sand piles ahead of the tool");
    assert_no_grain_lost(&w);
}

/// A wide pile on a thin base, the tapping tests' sand.
fn tap_pile() -> InitialSand {
    InitialSand::Piles {
        region: RegionM {
            x_m: [-0.07, 0.03],
            y_m: [-0.05, 0.05],
        },
        base_height_m: 0.008,
        piles: vec![Pile {
            center_m: [-0.02, 0.0],
            radius_m: 0.04,
            height_m: 0.035,
        }],
        surface: None,
    }
}

#[test]
fn tapping_lowers_the_local_height() {
    let mut w = world(&tap_pile(), BOX, true, SimConfig::default());
    let half = ToolShape::default().tip_half_extents_m;
    let spot = |w: &SandWorld| {
        w.heightmap(0.002)
            .mean_in([-0.02 - half[0], -0.02 + half[0]], [-half[1], half[1]])
    };
    let before = spot(&w);
    run_action(
        &mut w,
        &ScriptedAction::Tap {
            at_m: [-0.02, 0.0],
            bottom_z_m: Some(0.012),
        },
        &params(),
    )
    .expect("tap runs");
    let after = spot(&w);
    eprintln!(
        "height under the tap {:.1} mm -> {:.1} mm",
        before * 1e3,
        after * 1e3
    );
    assert!(after < before - 0.004, "tap lowers: {before} -> {after}");
    assert_no_grain_lost(&w);
}

#[test]
fn a_tap_on_the_contour_spreads_it_outward() {
    // The paper (Sect. 8.2): "tapping on the kinetic sand boundaries may cause its expansion
    // and alter the shape contours". A tap whose footprint straddles the bed's edge presses the
    // sand there down and out onto the floor; the contour away from the tap stays put.
    let mut w = world(&bed(0.024), BOX, true, SimConfig::default());
    let half = ToolShape::default().tip_half_extents_m;
    // The contour: the last x (1 mm steps) where the sand stands at least a grain radius high.
    let contour_x = |h: &sandservo_sim::Heightmap, y: f64| {
        (0..140)
            .map(|i| -0.08 + f64::from(i) * 0.001)
            .filter(|x| h.at(*x, y) > 0.003)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let rows = |lo: f64, hi: f64| -> Vec<f64> {
        (0..5)
            .map(|i| lo + (hi - lo) * f64::from(i) / 4.0)
            .collect()
    };
    let mean_contour = |h: &sandservo_sim::Heightmap, ys: &[f64]| {
        ys.iter().map(|y| contour_x(h, *y)).sum::<f64>() / ys.len() as f64
    };
    let tapped = rows(-half[1] * 0.6, half[1] * 0.6);
    let far = rows(0.028, 0.036);
    let before = w.heightmap(0.002);
    run_action(
        &mut w,
        &ScriptedAction::Tap {
            at_m: [0.0, 0.0],
            bottom_z_m: Some(0.010),
        },
        &params(),
    )
    .expect("tap runs");
    let after = w.heightmap(0.002);
    let spread = mean_contour(&after, &tapped) - mean_contour(&before, &tapped);
    let far_moved = mean_contour(&after, &far) - mean_contour(&before, &far);
    eprintln!(
        "tap on the contour: contour under the tap moved {:.1} mm outward, {:.1} mm far from it",
        spread * 1e3,
        far_moved * 1e3
    );
    assert!(
        spread > 0.003,
        "the contour spreads under the tap: {spread} m"
    );
    assert!(
        far_moved.abs() < 0.003,
        "far from the tap it stays: {far_moved} m"
    );
    assert_no_grain_lost(&w);
}

/// Mean of heightmaps on the same grid.
fn mean_heightmap(maps: &[sandservo_sim::Heightmap]) -> sandservo_sim::Heightmap {
    let mut mean = maps[0].clone();
    for (i, h) in mean.height_m.iter_mut().enumerate() {
        *h = maps.iter().map(|m| m.height_m[i]).sum::<f64>() / maps.len() as f64;
    }
    mean
}

/// RMS difference, m, between the mean heightmaps of `action` run with the activity window and
/// with every grain dynamic, over five initial states nudged by 0 to 4 um (printed with
/// the single-run difference and the chaos floor).
fn window_vs_all_dynamic_m(what: &str, initial: &InitialSand, action: &ScriptedAction) -> f64 {
    window_vs_all_dynamic_of_m(
        what,
        &MaterialSpec::default(),
        &SimConfig::default(),
        initial,
        action,
    )
}

/// [`window_vs_all_dynamic_m`] for the material `spec` under `config`.
fn window_vs_all_dynamic_of_m(
    what: &str,
    spec: &MaterialSpec,
    config: &SimConfig,
    initial: &InitialSand,
    action: &ScriptedAction,
) -> f64 {
    let run = |all_dynamic: bool, nudge_m: f64| {
        let config = SimConfig {
            all_dynamic,
            ..config.clone()
        };
        let mut w = world_of(initial, BOX, spec, config, nudge_m, 11);
        run_action(&mut w, action, &params()).expect("action runs");
        assert_no_grain_lost(&w);
        w.heightmap(0.002)
    };
    let nudges = [0.0, 1e-6, 2e-6, 3e-6, 4e-6];
    let window: Vec<_> = nudges.iter().map(|n| run(false, *n)).collect();
    let dynamic: Vec<_> = nudges.iter().map(|n| run(true, *n)).collect();
    let floor = dynamic[0].rms_difference_m(&dynamic[1]).expect("same grid");
    let single = window[0].rms_difference_m(&dynamic[0]).expect("same grid");
    let rms = mean_heightmap(&window)
        .rms_difference_m(&mean_heightmap(&dynamic))
        .expect("same grid");
    eprintln!(
        "{what}: window vs all-dynamic: mean of {} runs {:.2} mm RMS (single runs {:.2} mm; \
         all-dynamic vs itself with a 1 um nudge {:.2} mm)",
        nudges.len(),
        rms * 1e3,
        single * 1e3,
        floor * 1e3
    );
    rms
}

#[test]
fn the_activity_window_agrees_with_all_dynamic_physics() {
    // A push is chaotic: nudging one grain by 1 um changes the outcome by ~1.8 mm RMS even with
    // every grain dynamic. So the window is judged on what it could change systematically: the
    // mean heightmap over five runs whose initial states differ by a 1-4 um nudge (with three,
    // the figure moved by 0.3 mm between two equally valid initial packings).
    let push = ScriptedAction::Push {
        from_m: [0.04, 0.01],
        to_m: [-0.03, 0.01],
        yaw_rad: 0.0,
    };
    let rms = window_vs_all_dynamic_m("push", &bed(0.02), &push);
    assert!(rms < 0.002, "RMS {rms} m");
}

#[test]
fn the_activity_window_agrees_with_all_dynamic_physics_for_a_tap() {
    // The window is shallow below a descending tool and behind a rising one: the sand a tap
    // displaces and the hole it leaves must come out as with every grain dynamic.
    let tap = ScriptedAction::Tap {
        at_m: [-0.02, 0.0],
        bottom_z_m: Some(0.012),
    };
    let rms = window_vs_all_dynamic_m("tap", &tap_pile(), &tap);
    assert!(rms < 0.002, "RMS {rms} m");
}

#[test]
fn the_window_is_shallow_behind_a_travelling_tool_and_around_a_still_or_rising_one() {
    // The tool hovers 5 mm over a settled 20 mm bed. Held still or rising it can reach no
    // grain soon, so only the trailing margin is woken; travelling toward the sand, the full
    // margin ahead of it is. (Base yaw is pi here: base +x is world -x, toward the bed.)
    let dynamic_after = |trailing_m: f64, command: ToolCommand| -> usize {
        let config = SimConfig {
            activity_margin_trailing_m: trailing_m,
            ..SimConfig::default()
        };
        let mut w = world(&bed(0.02), BOX, true, config);
        w.place_tool([-0.03, 0.0, 0.025], 0.0).expect("place");
        for _ in 0..6 {
            w.set_command(command).expect("command");
            w.step();
        }
        w.dynamic_grains()
    };
    let still = ToolCommand::STOP;
    let rising = ToolCommand {
        vz_m_per_s: 0.05,
        ..ToolCommand::STOP
    };
    let travelling = ToolCommand {
        vx_m_per_s: 0.05,
        ..ToolCommand::STOP
    };
    let full = SimConfig::default().activity_margin_m;
    let shallow = SimConfig::default().activity_margin_trailing_m;
    let counts =
        [still, rising, travelling].map(|c| [dynamic_after(shallow, c), dynamic_after(full, c)]);
    eprintln!(
        "dynamic grains (trailing margin {shallow} m vs {full} m): still {:?}, rising {:?}, \
         travelling {:?}",
        counts[0], counts[1], counts[2]
    );
    for (what, [s, f]) in [("still", counts[0]), ("rising", counts[1])] {
        assert!(s > 0, "{what}: the grains under the tool are woken");
        assert!(2 * s < f, "{what}: shallow window {s} vs full {f}");
    }
    let [travel_shallow, travel_full] = counts[2];
    assert!(
        travel_shallow > 2 * counts[0][0],
        "travelling: the full margin ahead ({travel_shallow} vs still {})",
        counts[0][0]
    );
    assert!(travel_shallow < travel_full, "and less behind it");
}

/// A settled bed of `spec` under `config`, 20 cm deep (along `-x`) and 14 cm wide with a
/// straight contour at `x = 0`, in a 42 x 18 cm box, from the packing seed `seed`.
fn long_bed_world_of(spec: &MaterialSpec, config: SimConfig, seed: u64) -> SandWorld {
    let initial = InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.2, 0.0],
            y_m: [-0.07, 0.07],
        },
        height_m: 0.024,
        surface: None,
    };
    world_of(&initial, [0.42, 0.18], spec, config, 0.0, seed)
}

/// The fraction of heightmap cells (2 mm) inside `x_m` x `y_m` whose sand is higher than
/// `min_height_m`.
fn covered_fraction(w: &SandWorld, x_m: [f64; 2], y_m: [f64; 2], min_height_m: f64) -> f64 {
    let hm = w.heightmap(0.002);
    let (mut cells, mut covered) = (0usize, 0usize);
    for j in 0..hm.ny {
        for i in 0..hm.nx {
            let c = hm.cell_center_m(i, j);
            if c[0] > x_m[0] && c[0] < x_m[1] && c[1] > y_m[0] && c[1] < y_m[1] {
                cells += 1;
                if hm.height_m[j * hm.nx + i] > min_height_m {
                    covered += 1;
                }
            }
        }
    }
    covered as f64 / cells.max(1) as f64
}

/// A 6 cm push into a straight contour on three packings of `spec` under `config` (a push is
/// chaotic): the means of the fraction of the tool's swept footprint that is covered, of the
/// sand one grain diameter beside it still standing, and of the height above the bed piled
/// ahead of the tool, m; no grain is lost.
fn single_push_outcome(what: &str, spec: &MaterialSpec, config: &SimConfig) -> (f64, f64, f64) {
    let half = ToolShape::default().tip_half_extents_m;
    let (mut footprint, mut walls, mut ahead) = (0.0, 0.0, 0.0);
    let seeds = [11u64, 12, 13];
    for &seed in &seeds {
        let mut w = long_bed_world_of(spec, config.clone(), seed);
        let d = 2.0 * w.material().grain_radius_m;
        let bed = w.heightmap(0.002).mean_in([-0.15, -0.12], [-0.05, 0.05]);
        let depth = 0.06;
        push_six_cm_at(&mut w, 0.0);
        let x = [-depth + 0.002, -0.002];
        let f = covered_fraction(&w, x, [-half[1] + 0.001, half[1] - 0.001], 0.003);
        let wall = 0.5
            * (covered_fraction(&w, x, [half[1] + d, half[1] + 2.0 * d], 0.01)
                + covered_fraction(&w, x, [-half[1] - 2.0 * d, -half[1] - d], 0.01));
        let pile = w
            .heightmap(0.002)
            .mean_in([-depth - 0.02, -depth], [-half[1], half[1]]);
        eprintln!(
            "6 cm push, {what}, packing {seed}: footprint {:.1} % covered, walls {:.0} % \
             standing, {:.1} mm piled ahead (bed {:.1} mm)",
            100.0 * f,
            100.0 * wall,
            pile * 1e3,
            bed * 1e3
        );
        footprint += f / seeds.len() as f64;
        walls += wall / seeds.len() as f64;
        ahead += (pile - bed) / seeds.len() as f64;
        assert_no_grain_lost(&w);
    }
    eprintln!(
        "6 cm push, {what}, mean of {} packings: footprint {:.1} % covered (target <= 10 %), \
         walls {:.0} % standing, {:.1} mm above the bed ahead",
        seeds.len(),
        100.0 * footprint,
        100.0 * walls,
        ahead * 1e3
    );
    (footprint, walls, ahead)
}

#[test]
fn a_six_cm_push_leaves_a_clean_notch_with_walls_at_its_sides() {
    // The tool's swept footprint is at most 10 % covered, the sand one grain diameter beside
    // it still stands (the walls are within a diameter of the footprint's sides), the pushed
    // sand is piled ahead of the tool, and no grain is lost.
    let (footprint, walls, ahead) = single_push_outcome(
        "default material",
        &MaterialSpec::default(),
        &SimConfig::default(),
    );
    assert!(
        footprint <= 0.10,
        "footprint {:.1} % covered",
        100.0 * footprint
    );
    assert!(walls >= 0.8, "walls {:.0} % standing", 100.0 * walls);
    assert!(
        ahead > 0.003,
        "sand piles ahead of the tool: {:.1} mm",
        ahead * 1e3
    );
}

/// A 6 cm push along `-x` at `y`, as in the six-cm test: descend at `x = 0.03`, push the
/// tool's front face 6 cm past the contour, lift, settle.
fn push_six_cm_at(w: &mut SandWorld, y: f64) {
    let half = ToolShape::default().tip_half_extents_m;
    let end_x = -0.06 + half[0];
    move_to(w, [0.03, y, 0.07], 0.05, 0.05, 10.0).expect("travel");
    move_to(w, [0.03, y, 0.002], 0.05, 0.05, 10.0).expect("descend");
    move_to(w, [end_x, y, 0.002], 0.05, 0.05, 30.0).expect("push");
    move_to(w, [end_x, y, 0.07], 0.05, 0.05, 10.0).expect("lift");
    w.settle_local(2.0).expect("comes to rest");
}

/// Covered fraction of each 2 mm strip along `y` in `y_m` (cells over `x_m`), as text.
fn strip_profile(w: &SandWorld, x_m: [f64; 2], y_m: [f64; 2], min_height_m: f64) -> String {
    let mut s = String::new();
    let mut y = y_m[0];
    while y < y_m[1] - 1e-9 {
        let f = covered_fraction(w, x_m, [y, y + 0.002], min_height_m);
        s.push_str(&format!("{:.0}:{:.0} ", (y + 0.001) * 1e3, 100.0 * f));
        y += 0.002;
    }
    s
}

/// Two 6 cm pushes whose footprints abut at `y = 0` (the tool is 20 mm wide) on three
/// packings of `spec` under `config`: the mean fraction of the union of the footprints that
/// is covered, printed with each packing's channels and strips (`what` names the material).
fn two_push_union_covered(what: &str, spec: &MaterialSpec, config: &SimConfig) -> f64 {
    let half = ToolShape::default().tip_half_extents_m;
    let depth = 0.06;
    let x = [-depth + 0.002, -0.002];
    let union_y = [-2.0 * half[1] + 0.001, 2.0 * half[1] - 0.001];
    let seeds = [11u64, 12, 13];
    let mut mean = 0.0;
    for &seed in &seeds {
        let mut w = long_bed_world_of(spec, config.clone(), seed);
        push_six_cm_at(&mut w, -half[1]);
        let first = covered_fraction(&w, x, [-2.0 * half[1] + 0.001, -0.001], 0.003);
        push_six_cm_at(&mut w, half[1]);
        let f1 = covered_fraction(&w, x, [-2.0 * half[1] + 0.001, -0.001], 0.003);
        let f2 = covered_fraction(&w, x, [0.001, 2.0 * half[1] - 0.001], 0.003);
        let f = covered_fraction(&w, x, union_y, 0.003);
        eprintln!(
            "two pushes, {what}, packing {seed}: union {:.1} % covered (channel 1 {:.1} % after \
             its push, {:.1} % after the second; channel 2 {:.1} %)",
            100.0 * f,
            100.0 * first,
            100.0 * f1,
            100.0 * f2
        );
        eprintln!(
            "  strips y mm:% {}",
            strip_profile(&w, x, [-0.024, 0.024], 0.003)
        );
        mean += f / seeds.len() as f64;
        assert_no_grain_lost(&w);
    }
    eprintln!(
        "two pushes, {what}, mean of {} packings: union {:.1} % covered (target <= 10 %)",
        seeds.len(),
        100.0 * mean
    );
    mean
}

#[test]
fn two_pushes_one_tool_width_apart_leave_no_ridge_between_them() {
    // The strip between the two channels must not give way sideways into the first one (it
    // did with half the cohesion, Bond 8: 19.5 % of the union covered), and the fresh bed
    // flings no grain out of the box while it consolidates (undamped, this cohesion loses
    // grains over the wall).
    let mean = two_push_union_covered(
        "default material",
        &MaterialSpec::default(),
        &SimConfig::default(),
    );
    assert!(mean <= 0.10, "union {:.1} % covered", 100.0 * mean);
}

/// Width of the notch a scripted 5 cm push along `-x` at `yaw_rad` cuts into a straight
/// contour (the 2 mm strips along `y` whose cells over the notch's depth are at most half
/// covered), m, and the tool's yaw after the push.
fn scripted_notch_width_m(yaw_rad: f64) -> (f64, f64) {
    let mut w = long_bed_world_of(&MaterialSpec::default(), SimConfig::default(), 11);
    let push = ScriptedAction::Push {
        from_m: [0.04, 0.0],
        to_m: [-0.05 + 0.012, 0.0],
        yaw_rad,
    };
    run_action(&mut w, &push, &params()).expect("the push runs");
    assert_no_grain_lost(&w);
    let x = [-0.04, -0.008];
    let mut cleared = 0usize;
    let mut y = -0.03;
    while y < 0.03 - 1e-9 {
        if covered_fraction(&w, x, [y, y + 0.002], 0.003) <= 0.5 {
            cleared += 1;
        }
        y += 0.002;
    }
    eprintln!(
        "scripted push at yaw {yaw_rad:.3} rad: {}",
        strip_profile(&w, x, [-0.03, 0.03], 0.003)
    );
    (cleared as f64 * 0.002, w.tool_state().yaw_rad)
}

#[test]
fn a_scripted_push_turns_the_tool_to_its_yaw() {
    // At yaw 0 the tip's 20 mm side faces the push; turned by 45 deg its corner leads and it
    // sweeps 24 sin 45 + 20 cos 45 = 31 mm across. The notch must widen by well over a grain
    // diameter (6 mm); a push that ignores its yaw cuts the same notch twice.
    let (straight, yaw_straight) = scripted_notch_width_m(0.0);
    let quarter = std::f64::consts::FRAC_PI_4;
    let (turned, yaw_turned) = scripted_notch_width_m(quarter);
    eprintln!(
        "notch {:.0} mm at yaw 0, {:.0} mm at 45 deg",
        straight * 1e3,
        turned * 1e3
    );
    assert!(yaw_straight.abs() < 2e-3, "yaw {yaw_straight}");
    assert!((yaw_turned - quarter).abs() < 2e-3, "yaw {yaw_turned}");
    assert!(
        (0.016..=0.026).contains(&straight),
        "the 20 mm face cuts a {:.0} mm notch",
        straight * 1e3
    );
    assert!(
        turned >= straight + 0.006,
        "turned 45 deg: {:.0} mm against {:.0} mm",
        turned * 1e3,
        straight * 1e3
    );
}

/// Loose, rough sand (tapping experiment 2's kind), built loose.
fn loose_world() -> SandWorld {
    let initial = InitialSand::Loose {
        region: RegionM {
            x_m: [-0.07, 0.03],
            y_m: [-0.05, 0.05],
        },
        mean_height_m: 0.02,
        roughness_m: 0.006,
        surface: None,
    };
    assert!(initial.is_loose());
    let material = SandMaterial::from_spec(&MaterialSpec::default()).expect("valid material");
    let centers =
        init::grain_centers(&initial, None, material.grain_radius_m, BOX, 11).expect("grains");
    let sandbox = SandboxView {
        inner_size_m: [BOX[0] as f32, BOX[1] as f32],
        wall_height_m: 0.06,
        wall_thickness_m: 0.01,
    };
    let mut w = SandWorld::builder(material, sandbox, &centers)
        .base_yaw_rad(std::f64::consts::PI)
        .seed(11)
        .tool_start_m([0.05, 0.0, 0.07])
        .surface(initial.surface())
        .build()
        .expect("valid world");
    w.settle(0.5, 1.5).expect("settles");
    w
}

#[test]
fn a_tap_presses_the_loose_sand_under_its_face_and_nothing_else() {
    // The paper (Sect. 4): a tap "adjusts the height and compactness of the kinetic sand";
    // in `ref_tap2.png` the tapped square is smooth and the loose sand around it crumbly.
    let mut w = loose_world();
    let n = w.grain_count();
    assert!(
        w.loose_flags().iter().all(|l| *l),
        "loose sand starts loose"
    );
    // A push through loose sand moves it but does not press it.
    run_action(
        &mut w,
        &ScriptedAction::Push {
            from_m: [0.05, -0.03],
            to_m: [0.0, -0.03],
            yaw_rad: 0.0,
        },
        &params(),
    )
    .expect("push runs");
    assert!(w.loose_flags().iter().all(|l| *l), "a push presses nothing");

    let at = [-0.02f32, 0.01];
    let face_z_m = 0.012f32;
    let half = ToolShape::default().tip_half_extents_m.map(|h| h as f32);
    let r = w.material().grain_radius_m as f32;
    // Columns of 3 mm well inside the footprint, and the top grain of each.
    let cell = 0.003f32;
    let column = |c: &[f32; 3]| {
        let (dx, dy) = (c[0] - at[0], c[1] - at[1]);
        (dx.abs() < half[0] - r && dy.abs() < half[1] - r)
            .then(|| ((dx / cell).floor() as i32, (dy / cell).floor() as i32))
    };
    let tops = |centers: &[[f32; 3]]| {
        let mut top: std::collections::HashMap<(i32, i32), usize> = Default::default();
        for (i, c) in centers.iter().enumerate() {
            if let Some(key) = column(c) {
                let e = top.entry(key).or_insert(i);
                if centers[*e][2] < c[2] {
                    *e = i;
                }
            }
        }
        top
    };
    run_action(
        &mut w,
        &ScriptedAction::Tap {
            at_m: [f64::from(at[0]), f64::from(at[1])],
            bottom_z_m: Some(f64::from(face_z_m)),
        },
        &params(),
    )
    .expect("tap runs");
    assert_no_grain_lost(&w);
    let centers = w.grain_centers_m();
    let loose = w.loose_flags();
    // Every grain beyond the footprint's edge (two grain diameters of slack: the face pushes
    // some sand sideways) is still loose.
    for (i, c) in centers.iter().enumerate() {
        let (dx, dy) = (c[0] - at[0], c[1] - at[1]);
        if dx.abs() > half[0] + 4.0 * r || dy.abs() > half[1] + 4.0 * r {
            assert!(
                loose[i],
                "grain {i} at {c:?} outside the footprint was pressed"
            );
        }
    }
    // Under the face, the sand's top layer (the top grain of each column, but for holes a
    // grain diameter or more below the highest) is pressed: what the camera sees there.
    let after = tops(centers);
    let highest = after
        .values()
        .map(|&i| centers[i][2])
        .fold(f32::MIN, f32::max);
    let surface: Vec<usize> = after
        .values()
        .copied()
        .filter(|&i| centers[i][2] > highest - 2.0 * r)
        .collect();
    let pressed = surface.iter().filter(|&&i| !loose[i]).count();
    eprintln!(
        "top-layer grains pressed under the face: {pressed} of {} ({} columns); {} of {n} \
         grains pressed",
        surface.len(),
        after.len(),
        loose.iter().filter(|l| !**l).count()
    );
    assert!(surface.len() >= 6, "{} top-layer columns", surface.len());
    assert!(
        pressed * 10 >= surface.len() * 9,
        "{pressed} of {} top-layer grains under the face pressed",
        surface.len()
    );

    // A snapshot carries the pressed state.
    let bytes = w.snapshot_bytes().expect("snapshot");
    let mut fresh = loose_world();
    fresh.restore_bytes(&bytes).expect("restore");
    assert_eq!(fresh.loose_flags(), w.loose_flags());
}
