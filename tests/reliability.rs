//! The reliability cases of a hostile but realistic user (issue 39): nothing of the user's is
//! ever deleted, one writer per folder, no setting silently ignored, set-ups that stay
//! bounded, aggregates over finished runs only, a run finished only when all its files are
//! in place, each photograph its own sensor noise. Each test reproduces the case as the
//! issue gives it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{output_text, succeeded_or_skip};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-rel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

fn sandservo() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sandservo"));
    cmd.env_remove("RUST_BACKTRACE");
    cmd
}

fn run(args: &[&str]) -> Output {
    sandservo().args(args).output().expect("sandservo runs")
}

/// `sandservo run push_small --max-iters 1 --out OUT EXTRA...` (a run of a few seconds).
fn run_small(out: &Path, extra: &[&str]) -> Output {
    sandservo()
        .args(["run", "push_small", "--max-iters", "1", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("sandservo runs")
}

/// The TOML text of a built-in scene.
fn builtin_toml(name: &str) -> String {
    sandservo::scenes::builtin()
        .iter()
        .find(|b| b.name == name)
        .expect("a built-in scene")
        .toml
        .to_string()
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Item 1: a folder of files named like a run's, written by the user, is refused by `run`
/// whatever the flag, naming a file, and nothing in it is deleted.
#[test]
fn a_users_files_named_like_a_runs_are_never_deleted() {
    let d = scratch("foreign").join("d");
    std::fs::create_dir_all(&d).expect("dir");
    let mine = [
        ("draft.tmp", "x"),
        ("report.json", "{}"),
        ("report.html", "h"),
        ("report_figure1.png", "p"),
    ];
    for (f, text) in mine {
        std::fs::write(d.join(f), text).expect("file");
    }
    for flag in ["--resume", "--overwrite"] {
        let out = run_small(&d, &[flag]);
        let text = output_text(&out);
        assert!(!out.status.success(), "{flag}: accepted: {text}");
        assert!(text.contains("draft.tmp"), "{flag}: names the file: {text}");
        for (f, want) in mine {
            assert_eq!(
                std::fs::read_to_string(d.join(f)).expect("kept"),
                want,
                "{flag}: {f}"
            );
        }
        assert_eq!(names(&d).len(), 4, "{flag}: nothing added: {:?}", names(&d));
    }
}

/// Item 2: `bench-policies` and `suite` refuse an `--out` that holds the user's files.
#[test]
fn bench_policies_and_suite_do_not_take_over_a_users_folder() {
    let root = scratch("bench-foreign");
    for (cmd, file) in [
        ("bench-policies", "table.csv"),
        ("suite", "suite.html"),
        ("suite", "table.json"),
    ] {
        let u = root.join(format!("{cmd}-{file}"));
        std::fs::create_dir_all(&u).expect("dir");
        std::fs::write(u.join(file), "mine").expect("file");
        let mut args = vec![cmd, "--seeds", "1", "--max-iters", "1", "--out"];
        let out_arg = u.to_string_lossy().into_owned();
        args.push(&out_arg);
        if cmd == "bench-policies" {
            args.extend(["--scenes", "push_small", "--strategies", "max"]);
        } else {
            args.extend([
                "paper",
                "--push-scenes",
                "push_small",
                "--tap-scenes",
                "none",
                "--push-tap-scenes",
                "none",
            ]);
        }
        let out = run(&args);
        let text = output_text(&out);
        assert!(!out.status.success(), "{cmd}: accepted: {text}");
        assert!(text.contains(file), "{cmd}: names {file}: {text}");
        assert_eq!(std::fs::read_to_string(u.join(file)).expect("kept"), "mine");
        assert_eq!(names(&u), vec![file.to_string()], "{cmd}: nothing added");
    }
}

/// The same rule for a sweep's folder (a sweep keeps no folder-wide lock, its shards write
/// at once): a folder with the user's files and no plan is refused, untouched.
#[test]
fn a_sweep_does_not_take_over_a_users_folder() {
    let root = scratch("sweep-foreign");
    let plan = root.join("plan.toml");
    std::fs::write(
        &plan,
        "name = \"t\"\nscenes = [\"push_small\"]\nstrategies = [\"max\"]\nseeds = 1\n\
         max_iterations = 1\ntermination = \"budget\"\n",
    )
    .expect("plan");
    let u = root.join("u");
    std::fs::create_dir_all(&u).expect("dir");
    std::fs::write(u.join("table.csv"), "mine").expect("file");
    let out = run(&[
        "sweep",
        &plan.to_string_lossy(),
        "--out",
        &u.to_string_lossy(),
    ]);
    let text = output_text(&out);
    assert!(!out.status.success(), "accepted: {text}");
    assert!(text.contains("table.csv"), "{text}");
    assert_eq!(names(&u), vec!["table.csv".to_string()], "untouched");
}

/// Starts `sandservo ARGS` and waits until `folder` is locked by it (its `.lock` names its
/// pid), or returns its output when it ends first.
fn start_holding(args: &[&str], folder: &Path) -> Result<Child, Output> {
    let mut child = sandservo()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let pid = format!("pid {} ", child.id());
    let t0 = Instant::now();
    loop {
        let holder = std::fs::read_to_string(folder.join(".lock")).unwrap_or_default();
        if holder.starts_with(&pid) {
            return Ok(child);
        }
        if child.try_wait().expect("status").is_some() {
            return Err(child.wait_with_output().expect("output"));
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "never locked");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Item 3: one writer per folder: a second `run` (any flag) or `bench-policies` on a folder
/// in use is refused at once, naming the holder; the first run is not disturbed.
#[test]
fn a_folder_in_use_refuses_a_second_writer_naming_the_holder() {
    let test = "a_folder_in_use_refuses_a_second_writer_naming_the_holder";
    let root = scratch("lock");
    let d = root.join("d");
    let ds = d.to_string_lossy().into_owned();
    let first = [
        "run",
        "push_small",
        "--termination",
        "budget",
        "--max-iters",
        "6",
        "--out",
        &ds,
    ];
    let child = match start_holding(&first, &d) {
        Ok(c) => c,
        Err(out) => {
            succeeded_or_skip(test, &out);
            panic!("{test}: ended before locking: {}", output_text(&out));
        }
    };
    let pid = child.id();
    for extra in [&["--overwrite"][..], &["--resume"][..]] {
        let mut args = vec!["run", "push_small", "--strategy", "average", "--out", &ds];
        args.extend(extra);
        let t = Instant::now();
        let out = run(&args);
        let text = output_text(&out);
        assert!(
            !out.status.success(),
            "{extra:?}: a second writer ran: {text}"
        );
        assert!(
            text.contains("in use by") && text.contains(&format!("pid {pid}")),
            "{extra:?}: names the holder: {text}"
        );
        assert!(t.elapsed() < Duration::from_secs(20), "refused at once");
    }
    let out = child.wait_with_output().expect("first ends");
    if !succeeded_or_skip(test, &out) {
        return;
    }
    let summary = std::fs::read_to_string(d.join("summary.json")).expect("summary");
    assert!(summary.contains("\"strategy\": \"max\""), "the first run's");
    let events = std::fs::read_to_string(d.join("events.jsonl")).expect("events");
    for line in events.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("whole lines only");
        assert!(v.is_object());
    }

    // Two benchmarks on one folder.
    let b = root.join("bench");
    let bs = b.to_string_lossy().into_owned();
    let bench = [
        "bench-policies",
        "--scenes",
        "push_small",
        "--strategies",
        "max",
        "--seeds",
        "1",
        "--max-iters",
        "2",
        "--out",
        &bs,
    ];
    let child = start_holding(&bench, &b).expect("the first benchmark locks its folder");
    let out = run(&bench);
    let text = output_text(&out);
    assert!(!out.status.success(), "a second benchmark ran: {text}");
    assert!(text.contains("in use by"), "{text}");
    let out = child.wait_with_output().expect("first ends");
    succeeded_or_skip(test, &out);
}

/// Item 4: robot fields in `--params` are refused, naming the scene field that sets them.
#[test]
fn robot_fields_in_params_are_refused_naming_the_scene_field() {
    let dir = scratch("params");
    for (field, value, scene_field) in [
        ("push_height_m", "0.03", "robot.push_height_m"),
        ("speed_xy_m_per_s", "0.1", "robot.speed_xy_m_per_s"),
        ("home_px", "[400, 300]", "robot.home_px"),
        ("tap_height_m", "0.01", "robot.tap_height_m"),
    ] {
        let p = dir.join(format!("{field}.json"));
        std::fs::write(&p, format!("{{\"servo\": {{\"{field}\": {value}}}}}")).expect("file");
        let out = run(&[
            "run",
            "push_small",
            "--params",
            &p.to_string_lossy(),
            "--out",
            &dir.join("out").to_string_lossy(),
        ]);
        let text = output_text(&out);
        assert!(!out.status.success(), "{field}: accepted: {text}");
        assert!(
            text.contains(&format!("servo.{field}")) && text.contains(scene_field),
            "{field}: {text}"
        );
        assert!(
            !text.contains("building scene"),
            "refused before the set-up"
        );
    }
    // A servo field the params own still takes effect.
    let p = dir.join("own.json");
    std::fs::write(&p, r#"{"servo": {"reach_threshold_px": 2.5}}"#).expect("file");
    let params =
        sandservo::controller::Params::from_json(&std::fs::read_to_string(&p).expect("read"))
            .expect("a params field is accepted");
    assert!((params.servo.reach_threshold_px - 2.5).abs() < 1e-12);
}

/// Item 4, in a sweep: a robot field as an axis is refused (two cells with identical results
/// otherwise), naming the scene axis to use.
#[test]
fn a_robot_field_as_a_sweep_axis_is_refused() {
    let scene = sandservo::scenes::Scene::builtin("push_small").expect("scene");
    let setting: sandservo::sweep::plan::Setting =
        [("servo.push_height_m".to_string(), serde_json::json!(0.03))]
            .into_iter()
            .collect();
    let err =
        sandservo::sweep::plan::apply(&scene, &Default::default(), &setting).expect_err("refused");
    let msg = format!("{err:#}");
    assert!(msg.contains("scene.robot.push_height_m"), "{msg}");
    // The scene axis takes effect.
    let setting: sandservo::sweep::plan::Setting = [(
        "scene.robot.push_height_m".to_string(),
        serde_json::json!(0.004),
    )]
    .into_iter()
    .collect();
    let (scene, _) =
        sandservo::sweep::plan::apply(&scene, &Default::default(), &setting).expect("applies");
    assert!((scene.expect("changed").robot.push_height_m - 0.004).abs() < 1e-12);
}

fn scene_with(dir: &Path, name: &str, material_lines: &str) -> PathBuf {
    let text = builtin_toml("push_small").replace(
        "grain_radius_m = 0.004",
        &format!("grain_radius_m = 0.004\n{material_lines}"),
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("scene file");
    path
}

/// Item 5: frictionless sand (in range) sets up within a bounded memory (a grain flung out
/// of the box must not stretch the cohesion grid), and a set-up over the memory bound stops
/// with a message saying what did not settle, leaving no folder.
#[test]
fn extreme_materials_set_up_within_bounds_or_stop_saying_why() {
    let test = "extreme_materials_set_up_within_bounds_or_stop_saying_why";
    let dir = scratch("bounds");
    let frictionless = scene_with(&dir, "frictionless", "friction = 0.0");
    let out = sandservo()
        .args([
            "run",
            &frictionless.to_string_lossy(),
            "--no-cache",
            "--max-iters",
            "1",
            "--out",
        ])
        .arg(dir.join("f0"))
        .env("SANDSERVO_SIM_MEMORY_GIB", "0.75")
        .output()
        .expect("runs");
    if !succeeded_or_skip(test, &out) {
        return;
    }
    // Fine grains: 28,000 of them outgrow a small bound while the bed consolidates.
    let fine =
        builtin_toml("push_small").replace("grain_radius_m = 0.004", "grain_radius_m = 0.001");
    let fine_path = dir.join("fine.toml");
    std::fs::write(&fine_path, fine).expect("scene");
    let t = Instant::now();
    let out = sandservo()
        .args([
            "run",
            &fine_path.to_string_lossy(),
            "--no-cache",
            "--max-iters",
            "1",
            "--out",
        ])
        .arg(dir.join("fine"))
        .env("SANDSERVO_SIM_MEMORY_GIB", "0.4")
        .output()
        .expect("runs");
    let text = output_text(&out);
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("did not settle within bounds") && text.contains("grains"),
        "{text}"
    );
    assert!(t.elapsed() < Duration::from_secs(120), "stopped in time");
    assert!(
        !dir.join("fine").exists(),
        "no folder left: {:?}",
        names(&dir)
    );
}

/// Item 6: an interrupted run is counted, not averaged in.
#[test]
fn aggregates_use_finished_runs_only_and_count_the_interrupted() {
    let row = |seed: u64, termination: &str, final_error: f64| sandservo::policy_bench::RunRow {
        scene: "s".into(),
        strategy: "max".into(),
        seed,
        termination: termination.into(),
        k_end: if termination == "interrupted" { 1 } else { 10 },
        actions: 9,
        first_error: 0.6,
        final_error,
        final_iou: Some(0.9),
        final_height_rms_mm: None,
        final_shape_rms_mm: None,
        sim_s: 10.0,
        wall_s: 5.0,
    };
    let rows = [
        row(1, "max_iterations", 0.2),
        row(2, "max_iterations", 0.4),
        row(3, "interrupted", 0.6),
    ];
    let refs: Vec<_> = rows.iter().collect();
    let t = sandservo::policy_bench::summarize(&refs, String::new());
    assert_eq!((t.runs, t.interrupted, t.aborted), (2, 1, 0));
    let e = t.final_error.expect("figures");
    assert!((e.mean - 0.3).abs() < 1e-12, "{e:?}");
    assert!((t.iterations.expect("k").mean - 10.0).abs() < 1e-12);
}

/// Item 7: a run killed before its last file is not finished: `--resume` reruns it.
#[test]
fn a_run_without_all_its_files_is_not_finished() {
    let test = "a_run_without_all_its_files_is_not_finished";
    let dir = scratch("finish");
    let d = dir.join("d");
    let ds = d.to_string_lossy().into_owned();
    let args = ["run", "push_small", "--max-iters", "1", "--out", &ds];
    let out = run(&args);
    if !succeeded_or_skip(test, &out) {
        return;
    }
    let mut resume = args.to_vec();
    resume.push("--resume");
    let out = run(&resume);
    assert!(
        output_text(&out).contains("nothing to do"),
        "{}",
        output_text(&out)
    );
    // As a SIGKILL right after summary.json leaves it: truth.json half written, no report.
    std::fs::remove_file(d.join("truth.json")).expect("rm");
    std::fs::write(d.join("truth.json.tmp"), "{ half").expect("tmp");
    for f in ["report.html", ".finished"] {
        std::fs::remove_file(d.join(f)).expect("rm");
    }
    let out = run(&resume);
    let text = output_text(&out);
    assert!(out.status.success(), "{text}");
    assert!(!text.contains("nothing to do"), "rerun: {text}");
    for f in ["truth.json", "report.html", ".finished"] {
        assert!(d.join(f).exists(), "{f} in place");
    }
    assert!(!d.join("truth.json.tmp").exists());
}

/// Item 8: `render` and `render --desired` draw different sensor noise: the desired render is
/// the run's `I*` bit for bit, and the error between the two renders is the run's `e_1` scale.
#[test]
fn two_renders_are_two_photographs() {
    let test = "two_renders_are_two_photographs";
    let dir = scratch("render");
    let (init, desired) = (dir.join("init.png"), dir.join("desired.png"));
    for (path, extra) in [(&init, None), (&desired, Some("--desired"))] {
        let mut args = vec!["render".to_string(), "push_small".into(), "--out".into()];
        args.push(path.to_string_lossy().into_owned());
        args.extend(extra.map(String::from));
        let out = sandservo().args(&args).output().expect("renders");
        if !succeeded_or_skip(test, &out) {
            return;
        }
    }
    let d = dir.join("run");
    let out = run_small(&d, &[]);
    if !succeeded_or_skip(test, &out) {
        return;
    }
    let a = image::open(&desired).expect("render").to_rgb8();
    let b = image::open(d.join("desired.png")).expect("I*").to_rgb8();
    assert!(a == b, "render --desired is the run's I*");
    let error = |image: &Path| {
        let out = run(&[
            "vision",
            &image.to_string_lossy(),
            "--desired",
            &desired.to_string_lossy(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", output_text(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
        v["error"].as_f64().expect("e")
    };
    let renders = error(&init);
    let run_e1 = error(&d.join("iter_001.png"));
    assert!(
        (renders - run_e1).abs() < 0.03,
        "render vs render e = {renders:.3}, the run's I_1 vs I* {run_e1:.3}"
    );
}

/// Item 9: the smaller cases.
#[test]
fn the_smaller_cases_are_refused_or_said() {
    let test = "the_smaller_cases_are_refused_or_said";
    let dir = scratch("small");
    // Robot speeds far above the arm's are refused before the set-up.
    let text = builtin_toml("push_small").replace(
        "home_px = [480.0, 300.0]",
        "home_px = [480.0, 300.0]\nspeed_xy_m_per_s = 1e6",
    );
    let fast = dir.join("fast.toml");
    std::fs::write(&fast, text).expect("scene");
    let out = run(&[
        "run",
        &fast.to_string_lossy(),
        "--out",
        &dir.join("fast-out").to_string_lossy(),
    ]);
    let text = output_text(&out);
    assert!(
        !out.status.success() && text.contains("robot.speed_xy_m_per_s"),
        "{text}"
    );
    assert!(
        !text.contains("building scene"),
        "before the set-up: {text}"
    );

    // `train` does not replace an existing MODEL.json without --overwrite.
    let model = dir.join("m.safetensors");
    std::fs::write(dir.join("m.json"), "mine").expect("json");
    let out = run(&["train", "--out", &model.to_string_lossy(), "--epochs", "1"]);
    let text = output_text(&out);
    assert!(!out.status.success() && text.contains("m.json"), "{text}");
    assert_eq!(
        std::fs::read_to_string(dir.join("m.json")).expect("kept"),
        "mine"
    );

    // `dataset stats --out DIR` with DIR a folder: refused, no DIR.tmp left.
    let data = dir.join("data");
    std::fs::create_dir_all(&data).expect("dir");
    let row: Vec<String> = (0..40).map(|i| (100 + i).to_string()).collect();
    std::fs::write(
        data.join("U_push_contours_V3.txt"),
        format!("{}\n{}\n", row.join("\t"), row.join("\t")),
    )
    .expect("data");
    let stats = dir.join("stats");
    std::fs::create_dir_all(&stats).expect("dir");
    let out = run(&[
        "dataset",
        "stats",
        "--data",
        &data.to_string_lossy(),
        "--out",
        &stats.to_string_lossy(),
    ]);
    assert!(!out.status.success(), "{}", output_text(&out));
    assert!(!dir.join("stats.tmp").exists(), "{:?}", names(&dir));

    // A dataset file over its cap: the message does not call it a scene file.
    let f = std::fs::File::create(data.join("U_push_contours_V3.txt")).expect("file");
    f.set_len(65 << 20).expect("sparse");
    let out = run(&["dataset", "stats", "--data", &data.to_string_lossy()]);
    let text = output_text(&out);
    assert!(!out.status.success(), "{text}");
    assert!(!text.contains("scene") && text.contains("MiB"), "{text}");

    // `vision` says when it reads a grey image.
    let grey = dir.join("grey.png");
    image::GrayImage::from_pixel(64, 48, image::Luma([120]))
        .save(&grey)
        .expect("png");
    let out = run(&["vision", &grey.to_string_lossy(), "--json"]);
    let text = output_text(&out);
    assert!(text.contains("without colour"), "{test}: {text}");

    // `--overwrite` keeps the old run when the new set-up fails.
    let d = dir.join("old");
    let ds = d.to_string_lossy().into_owned();
    let out = run_small(&d, &[]);
    if !succeeded_or_skip(test, &out) {
        return;
    }
    let before = names(&d);
    let summary = std::fs::read(d.join("summary.json")).expect("summary");
    let out = sandservo()
        .args([
            "run",
            "push_small",
            "--max-iters",
            "1",
            "--overwrite",
            "--no-cache",
            "--out",
            &ds,
        ])
        .env("SANDSERVO_SIM_MEMORY_GIB", "0.01")
        .output()
        .expect("runs");
    let text = output_text(&out);
    assert!(
        !out.status.success() && text.contains("within bounds"),
        "{text}"
    );
    assert_eq!(names(&d), before, "the old run kept whole");
    assert_eq!(
        std::fs::read(d.join("summary.json")).expect("kept"),
        summary
    );
}

/// Item 9: a signal while the report is written: the run is whole (all its files, its
/// completion marker) and the exit status says it was interrupted.
#[test]
fn a_signal_while_the_report_is_written_is_reported() {
    let test = "a_signal_while_the_report_is_written_is_reported";
    let dir = scratch("late-signal");
    for attempt in 0..5 {
        let d = dir.join(format!("d{attempt}"));
        let mut child = sandservo()
            .args(["run", "push_small", "--max-iters", "1", "--out"])
            .arg(&d)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts");
        // summary.json is the loop's last file; truth.json and the report follow it.
        let t0 = Instant::now();
        while !d.join("summary.json").exists() && child.try_wait().expect("status").is_none() {
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "{test}: no summary"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        let in_window = !d.join(".finished").exists();
        let sent = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("kill")
            .success();
        let out = child.wait_with_output().expect("ends");
        if !(sent && in_window)
            || out.status.code() == Some(0) && !output_text(&out).contains("interrupted")
        {
            if !succeeded_or_skip(test, &out) {
                return;
            }
            eprintln!("{test}: attempt {attempt}: the signal missed the window; again");
            continue;
        }
        let text = output_text(&out);
        assert_eq!(out.status.code(), Some(130), "{test}: {text}");
        assert!(text.contains("interrupted"), "{text}");
        let summary = std::fs::read_to_string(d.join("summary.json")).expect("summary");
        if summary.contains("\"interrupted\"") {
            // The signal reached the loop's last step instead: a clean interrupted run.
            continue;
        }
        for f in ["truth.json", "report.html", ".finished"] {
            assert!(d.join(f).exists(), "{test}: {f} in place");
        }
        return;
    }
    eprintln!("{test}: the signal never fell in the report's window in 5 attempts");
}
