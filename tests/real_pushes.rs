//! Real pushes in the simulator (issue 38): the metric and both baselines reproduce the
//! figures measured on `cases.jsonl` (three cases by hand, the whole file), two replays land
//! closer to the real after-contour than leaving the sand as it was, a contour bed follows its
//! contour, a bed from `ref.png`'s sand mask renders as that mask, and bad case files are
//! refused before any work with the problem named.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sandservo::controller::Params;
use sandservo::controller::vision::{Vision, Workspace};
use sandservo::pushes::metric::{self, Summary};
use sandservo::pushes::replay::scene_for;
use sandservo::pushes::{PushCase, ReplaySettings, Replayer, cases, read_cases};
use sandservo::scenes::{InitialSand, real_data};
use sandservo::sim::camera::Camera;
use sandservo::sim::render::{CameraEffects, ENV_REQUIRE_ADAPTER, RenderConfig, Renderer};
use sandservo::sim::{SandMaterial, SandWorld, SimConfig};

fn cases_or_skip(test: &str) -> Option<Vec<PushCase>> {
    let dir = real_data::dir_or_skip(test)?;
    Some(read_cases(&dir.join("pushes/cases.jsonl")).expect("the shipped cases read"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "sandservo-real-pushes-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn summary_of(cases: &[PushCase], predict: fn(&PushCase) -> Vec<[f64; 2]>) -> Summary {
    let errors: Vec<f64> = cases
        .iter()
        .map(|c| {
            metric::score_baseline(c, &predict(c))
                .unwrap_or_else(|| panic!("case {}: no points kept", c.id))
                .error_px
        })
        .collect();
    metric::summary(&errors).expect("58 errors")
}

/// The first three cases' errors, computed by hand with an independent script (resample every
/// 2 px, keep the points near the push, average the two directed mean nearest distances).
#[test]
fn baselines_match_the_hand_computed_cases() {
    let Some(cases) = cases_or_skip("baselines_match_the_hand_computed_cases") else {
        return;
    };
    let identity = [33.7127, 21.3257, 18.7990];
    let footprint = [13.7554, 10.1337, 9.0825];
    for (i, case) in cases.iter().take(3).enumerate() {
        let id = metric::score_baseline(case, &metric::identity(case)).expect("kept");
        let fp = metric::score_baseline(case, &metric::footprint(case)).expect("kept");
        assert!(
            (id.error_px - identity[i]).abs() < 1e-3,
            "case {}: identity {} != {}",
            case.id,
            id.error_px,
            identity[i]
        );
        assert!(
            (fp.error_px - footprint[i]).abs() < 1e-3,
            "case {}: footprint {} != {}",
            case.id,
            fp.error_px,
            footprint[i]
        );
    }
}

/// The issue's figures: identity 27.1 px mean (median 25.5, p90 37.6), footprint 13.6 px
/// (11.1, 29.1).
#[test]
fn baselines_reproduce_the_file_figures() {
    let Some(cases) = cases_or_skip("baselines_reproduce_the_file_figures") else {
        return;
    };
    assert_eq!(cases.len(), 58);
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() < 0.05,
            "{what}: {got:.3} px, want {want}"
        );
    };
    let id = summary_of(&cases, metric::identity);
    close(id.mean, 27.1, "identity mean");
    close(id.median, 25.5, "identity median");
    close(id.p90, 37.6, "identity p90");
    let fp = summary_of(&cases, metric::footprint);
    close(fp.mean, 13.6, "footprint mean");
    close(fp.median, 11.1, "footprint median");
    close(fp.p90, 29.1, "footprint p90");
}

/// The metric itself: zero for the real after-contour scored against itself; the simulated
/// side is clipped to the real contours' box (a stray far edge does not count), the real side
/// is not.
#[test]
fn metric_is_zero_on_the_truth_and_clips_only_the_simulated_edge() {
    let Some(cases) =
        cases_or_skip("metric_is_zero_on_the_truth_and_clips_only_the_simulated_edge")
    else {
        return;
    };
    let case = &cases[0];
    let after = case.after_px.clone().expect("after");
    let s = metric::score(case, &after).expect("kept");
    assert!(s.error_px < 1e-9, "{s:?}");
    // A far stray segment outside the box grown by 10 px: clipped away.
    let mut stray = after.clone();
    stray.push([5.0, 5.0]);
    stray.push([5.0, 40.0]);
    let s = metric::score(case, &stray).expect("kept");
    assert!(
        s.error_px < 1e-9,
        "stray edge outside the box counted: {s:?}"
    );
    // An edge shifted 5 px across: about 5 px.
    let d = case.direction();
    let shifted: Vec<[f64; 2]> = after
        .iter()
        .map(|p| [p[0] - 5.0 * d[1], p[1] + 5.0 * d[0]])
        .collect();
    let s = metric::score(case, &shifted).expect("kept");
    assert!(s.error_px > 1.0 && s.error_px < 5.5, "{s:?}");
}

fn replayer_or_skip(test: &str) -> Option<Replayer> {
    match Replayer::new() {
        Ok(r) => Some(r),
        Err(e) if !std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1") => {
            eprintln!("{test}: skipped: {e:#}");
            None
        }
        Err(e) => panic!("{test}: {e:#}"),
    }
}

/// Two replays (a short and a long push) with today's sand: each lands closer to the real
/// after-contour than leaving the sand as it was.
#[test]
fn two_replays_beat_identity() {
    let test = "two_replays_beat_identity";
    let Some(cases) = cases_or_skip(test) else {
        return;
    };
    let Some(mut replayer) = replayer_or_skip(test) else {
        return;
    };
    let mut by_length: Vec<&PushCase> = cases.iter().collect();
    by_length.sort_by(|a, b| a.length_px().total_cmp(&b.length_px()));
    let settings = ReplaySettings::default();
    for case in [
        by_length[by_length.len() / 4],
        by_length[3 * by_length.len() / 4],
    ] {
        let replay = replayer.replay(case, &settings).expect("replays");
        assert!(
            replay.after_px.len() >= 10,
            "case {}: {} edge points",
            case.id,
            replay.after_px.len()
        );
        for w in replay.after_px.windows(2) {
            let step = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            assert!(
                step <= 5.0 || step > 8.0,
                "case {}: a {step:.1} px step inside a run",
                case.id
            );
        }
        let sim = metric::score(case, &replay.after_px)
            .expect("kept")
            .error_px;
        let identity = metric::score_baseline(case, &metric::identity(case))
            .expect("kept")
            .error_px;
        eprintln!(
            "case {}: replay {sim:.1} px, identity {identity:.1} px",
            case.id
        );
        assert!(
            sim < identity,
            "case {}: replay {sim:.1} px >= identity {identity:.1} px",
            case.id
        );
    }
}

/// A contour bed: every grain inside the bed's region, on the sand's side of the contour (or
/// within a grain of it), and every point of the contour within a grain of some grain.
#[test]
fn contour_bed_follows_its_contour() {
    let Some(cases) = cases_or_skip("contour_bed_follows_its_contour") else {
        return;
    };
    let case = &cases[0];
    let scene = scene_for(case, &ReplaySettings::default()).expect("scene");
    let InitialSand::Contour {
        region, height_m, ..
    } = &scene.initial
    else {
        panic!("a contour bed");
    };
    let camera = Camera::from_spec(&scene.camera).expect("camera");
    let world = SandWorld::unsettled(&scene, SimConfig::default()).expect("builds");
    let r_m = SandMaterial::from_spec(&scene.material)
        .expect("material")
        .grain_radius_m;
    let footprint = sandservo::sim::init::footprint(&scene.initial, &camera)
        .expect("footprint")
        .expect("a contour bed has one");
    // A grain's diameter in pixels on the bed's top plane.
    let c = camera
        .unproject_to_plane(320.0, 240.0, *height_m)
        .expect("centre");
    let px_per_m = {
        let a = camera.project([c[0], c[1], *height_m]).expect("a");
        let b = camera.project([c[0] + 0.01, c[1], *height_m]).expect("b");
        (b.u_px - a.u_px).hypot(b.v_px - a.v_px) / 0.01
    };
    let grain_px = 2.0 * r_m * px_per_m;
    let outline = footprint.outline().polygons_px();
    let dist_to_outline = |p: [f64; 2]| -> f64 {
        outline
            .iter()
            .flat_map(|poly| (0..poly.len()).map(move |i| (poly[i], poly[(i + 1) % poly.len()])))
            .map(|(a, b)| segment_distance(p, a, b))
            .fold(f64::INFINITY, f64::min)
    };
    let mut top_px = Vec::new();
    for g in world.grain_centers_m() {
        let (x, y) = (f64::from(g[0]), f64::from(g[1]));
        assert!(
            x >= region.x_m[0] - r_m
                && x <= region.x_m[1] + r_m
                && y >= region.y_m[0] - r_m
                && y <= region.y_m[1] + r_m,
            "grain at ({x:.4}, {y:.4}) outside the region {region:?}"
        );
        let p = camera.project([x, y, *height_m]).expect("in view");
        let p = [p.u_px, p.v_px];
        assert!(
            footprint.outline().contains(p) || dist_to_outline(p) <= grain_px,
            "grain at {p:?} px lies {:.1} px outside the outline (a grain is {grain_px:.1} px)",
            dist_to_outline(p)
        );
        top_px.push(p);
    }
    let region_px = |p: [f64; 2]| {
        camera.unproject_to_plane(p[0], p[1], 0.0).is_some_and(|w| {
            w[0] > region.x_m[0]
                && w[0] < region.x_m[1]
                && w[1] > region.y_m[0]
                && w[1] < region.y_m[1]
        })
    };
    for p in metric::resample(&case.before_px)
        .into_iter()
        .filter(|p| region_px(*p))
    {
        let nearest = top_px
            .iter()
            .map(|g| (g[0] - p[0]).hypot(g[1] - p[1]))
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= grain_px,
            "contour point {p:?}: nearest grain {nearest:.1} px away (a grain is {grain_px:.1} px)"
        );
    }
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// A bed from `ref.png` (a scene file with `kind = "image"`): its rendered sand mask, by the
/// controller's own segmentation, covers the real one with IoU >= 0.95.
#[test]
fn image_bed_renders_as_the_real_mask() {
    let test = "image_bed_renders_as_the_real_mask";
    let Some(dir) = real_data::dir_or_skip(test) else {
        return;
    };
    let photo = dir.join("images/ref.png");
    let folder = scratch("image-bed");
    let toml = builtin_with_image_bed(&photo);
    let scene_path = folder.join("from_ref.toml");
    std::fs::write(&scene_path, toml).expect("scene written");
    let scene = sandservo::beds::load(scene_path.to_str().expect("utf-8")).expect("loads");
    let camera = Camera::from_spec(&scene.camera).expect("camera");
    let mut renderer = match Renderer::new(
        &camera,
        RenderConfig {
            effects: CameraEffects::realsense(scene.seed),
            ..RenderConfig::default()
        },
    ) {
        Ok(r) => r,
        Err(e) if !std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1") => {
            eprintln!("{test}: skipped: {e}");
            return;
        }
        Err(e) => panic!("{test}: {e}"),
    };
    // Built and settled with the tool parked above the home pixel, as `sandservo render`.
    let world = SandWorld::from_scene(&scene).expect("settles");
    let rendered = renderer.render_colour(&world.view()).expect("renders");
    let vision = Vision::new(Params::default(), Workspace::whole_image()).expect("vision");
    let real = image::open(&photo).expect("ref.png").to_rgb8();
    let real_mask = vision.frame(&real).expect("frame").sand_mask().clone();
    let sim_mask = vision.frame(&rendered).expect("frame").sand_mask().clone();
    let (mut inter, mut union) = (0u64, 0u64);
    for (a, b) in real_mask.pixels().zip(sim_mask.pixels()) {
        let (a, b) = (a[0] > 0, b[0] > 0);
        inter += u64::from(a && b);
        union += u64::from(a || b);
    }
    let iou = inter as f64 / union as f64;
    eprintln!("{test}: IoU {iou:.4} over {union} px");
    assert!(
        iou >= 0.95,
        "rendered sand vs ref.png's: IoU {iou:.4} < 0.95"
    );
    let _ = std::fs::remove_dir_all(&folder);
}

/// `push_c`'s scene file with its flat bed replaced by an image bed from `photo` over the whole
/// box (the TOML a user writes).
fn builtin_with_image_bed(photo: &Path) -> String {
    let text = sandservo::scenes::builtin()
        .iter()
        .find(|b| b.name == "push_c")
        .expect("push_c")
        .toml;
    let mut value: toml::Table = toml::from_str(text).expect("push_c parses");
    let mut initial = toml::Table::new();
    initial.insert("kind".into(), "image".into());
    initial.insert("path".into(), photo.display().to_string().into());
    initial.insert("height_m".into(), 0.024.into());
    let mut region = toml::Table::new();
    region.insert(
        "x_m".into(),
        toml::Value::Array(vec![(-0.23).into(), 0.23.into()]),
    );
    region.insert(
        "y_m".into(),
        toml::Value::Array(vec![(-0.18).into(), 0.18.into()]),
    );
    initial.insert("region".into(), region.into());
    value.insert("initial".into(), initial.into());
    toml::to_string(&value).expect("serialises")
}

fn sandservo_cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(args)
        .current_dir(std::env::temp_dir())
        .output()
        .expect("the binary runs")
}

const GOOD: &str = r#"{"id": "ok", "start_px": [500, 200], "end_px": [400, 205], "before_px": [[420, 150], [421, 250]], "after_px": [[410, 150], [411, 250]]}"#;

/// Bad lines are refused before any work, with the line and the field named, and nothing
/// written.
#[test]
fn bad_case_files_are_refused_with_the_field_named() {
    cases::parse_case(GOOD).expect("the good line parses");
    let bad: [(&str, String, &str); 7] = [
        (
            "malformed JSON",
            "{\"id\": \"x\", ".into(),
            "malformed JSON",
        ),
        (
            "one point",
            GOOD.replace("[[420, 150], [421, 250]]", "[[420, 150]]"),
            "before_px",
        ),
        (
            "outside the image",
            GOOD.replace("[410, 150]", "[700, 150]"),
            "after_px[0]",
        ),
        (
            "zero-length push",
            GOOD.replace("[400, 205]", "[500, 200]"),
            "start_px",
        ),
        (
            "missing field",
            GOOD.replace("\"id\": \"ok\", ", ""),
            "`id`",
        ),
        (
            "wrong type",
            GOOD.replace("[500, 200]", "\"here\""),
            "start_px",
        ),
        ("unknown field", GOOD.replace("\"id\"", "\"idd\""), "idd"),
    ];
    for (what, line, field) in &bad {
        let err = format!("{:#}", cases::parse_case(line).expect_err(what));
        assert!(err.contains(field), "{what}: `{err}` does not name {field}");
    }
    // Through the command: the second line is bad; nothing is replayed or written.
    let folder = scratch("bad-input");
    let file = folder.join("cases.jsonl");
    std::fs::write(&file, format!("{GOOD}\n{}\n", bad[3].1)).expect("written");
    let out_dir = folder.join("out");
    let out = sandservo_cli(&[
        "pushes",
        "replay",
        file.to_str().expect("utf-8"),
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "accepted a zero-length push: {stderr}"
    );
    assert!(
        stderr.contains("line 2") && stderr.contains("start_px"),
        "{stderr}"
    );
    assert!(!out_dir.exists(), "the refused run created its folder");
    // Two lines with one id.
    std::fs::write(&file, format!("{GOOD}\n{GOOD}\n")).expect("written");
    let err = format!("{:#}", read_cases(&file).expect_err("duplicate id"));
    assert!(err.contains("line 2") && err.contains("`id`"), "{err}");
    let _ = std::fs::remove_dir_all(&folder);
}

/// `replay` on a two-case file writes one `replays.jsonl` line per case in the documented
/// format, the scores, and the report page; a second call resumes (nothing replayed again),
/// and a folder holding another run's settings is refused.
#[test]
fn replay_command_writes_the_documented_files_and_resumes() {
    let test = "replay_command_writes_the_documented_files_and_resumes";
    let Some(cases) = cases_or_skip(test) else {
        return;
    };
    if replayer_or_skip(test).is_none() {
        return;
    }
    let folder = scratch("command");
    let file = folder.join("two.jsonl");
    let lines: Vec<String> = cases
        .iter()
        .take(2)
        .map(|c| serde_json::to_string(c).expect("json"))
        .collect();
    std::fs::write(&file, lines.join("\n") + "\n").expect("written");
    let out_dir = folder.join("out");
    let args = [
        "pushes",
        "replay",
        file.to_str().expect("utf-8"),
        "--out",
        out_dir.to_str().expect("utf-8"),
    ];
    let out = sandservo_cli(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replays = std::fs::read_to_string(out_dir.join("replays.jsonl")).expect("replays");
    let rows: Vec<serde_json::Value> = replays
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(rows.len(), 2, "{replays}");
    for (row, case) in rows.iter().zip(&cases) {
        assert_eq!(row["id"], case.id.as_str());
        let pts = row["after_px"].as_array().expect("after_px");
        assert!(
            pts.len() >= 10
                && pts
                    .iter()
                    .all(|p| p.as_array().is_some_and(|a| a.len() == 2))
        );
        assert_eq!(
            row.as_object().expect("object").len(),
            2,
            "exactly id and after_px: {row}"
        );
    }
    for f in [
        "scores.json",
        "report.html",
        "histogram.png",
        "settings.json",
    ] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
    let scores: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.join("scores.json")).expect("scores"),
    )
    .expect("json");
    assert!(scores.to_string().contains("identity"), "{scores}");
    // Resume: the same command again replays nothing.
    let out = sandservo_cli(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(out_dir.join("replays.jsonl")).expect("replays"),
        replays,
        "resuming changed the replays"
    );
    // Other settings into the same folder: refused.
    let mut other = args.to_vec();
    other.extend(["--push-height-m", "0.004"]);
    let out = sandservo_cli(&other);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "mixed two settings in one folder");
    assert!(stderr.contains("settings"), "{stderr}");
    if let Some(dom) = common::dump_dom_or_skip(test, &out_dir.join("report.html")) {
        for c in cases.iter().take(2) {
            assert!(dom.contains(&c.id), "report misses case {}", c.id);
        }
    }
    let _ = std::fs::remove_dir_all(&folder);
}
