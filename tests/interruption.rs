//! Ctrl-C and SIGTERM stop `sandservo run` cleanly: the arm is stopped, the run folder is
//! finished (`summary.json` with `termination: interrupted` and the iterations done, complete
//! `events.jsonl` lines, `truth.json`), and the exit status is 128 + the signal. Also: an
//! output folder that already holds a run is refused, and replaced with `--overwrite`; `--resume`
//! keeps a finished run, and refuses one made with other flags.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sandservo::sim::render::ENV_REQUIRE_ADAPTER;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-int-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `sandservo run push_small` under the budget rule for `max_iters` pushes into `out`.
fn run_command(out: &Path, max_iters: u32, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sandservo"));
    cmd.args([
        "run",
        "push_small",
        "--termination",
        "budget",
        "--max-iters",
    ])
    .arg(max_iters.to_string())
    .args(extra)
    .arg("--out")
    .arg(out);
    cmd
}

fn start_run(out: &Path, extra: &[&str]) -> Child {
    run_command(out, 30, extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sandservo starts")
}

/// Waits until the run has observed `I_2` (its first push done), or returns the child's
/// output when it ends first (no adapter, or a failure).
fn wait_running(child: &mut Child, out: &Path) -> Result<(), String> {
    let t0 = Instant::now();
    loop {
        let text = std::fs::read_to_string(out.join("events.jsonl")).unwrap_or_default();
        if text.matches("\"event\":\"observed\"").count() >= 2 {
            return Ok(());
        }
        if let Some(status) = child.try_wait().expect("child status") {
            let output = child.stderr.take().map(|mut e| {
                let mut s = String::new();
                std::io::Read::read_to_string(&mut e, &mut s).ok();
                s
            });
            return Err(format!(
                "run ended early ({status}): {}",
                output.unwrap_or_default()
            ));
        }
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "run never got going"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn send(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .args([format!("-{signal}"), child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill -{signal}");
}

/// `true` when the test may not run here (no wgpu adapter and CI does not require one).
fn skip(test: &str, why: &str) -> bool {
    let required = std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1");
    if why.contains("no wgpu adapter") && !required {
        eprintln!("{test}: skipped: {why}");
        return true;
    }
    panic!("{test}: {why}");
}

fn interrupt_and_check(test: &str, signal: &str, code: i32) {
    let out = scratch(signal);
    let mut child = start_run(&out, &[]);
    if let Err(why) = wait_running(&mut child, &out)
        && skip(test, &why)
    {
        return;
    }
    let t = Instant::now();
    send(&child, signal);
    let output = child.wait_with_output().expect("child ends");
    let stopped_s = t.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&output.stderr);
    eprintln!(
        "{test}: {signal}: exit {:?} after {stopped_s:.2} s; {stderr}",
        output.status
    );
    assert_eq!(
        output.status.code(),
        Some(code),
        "{test}: exit status: {stderr}"
    );
    assert!(stderr.contains("interrupted"), "{test}: says so: {stderr}");
    assert!(
        stopped_s < 10.0,
        "{test}: stopped at once ({stopped_s:.1} s)"
    );

    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json kept"),
    )
    .expect("summary.json is whole");
    assert_eq!(summary["termination"]["rule"], "interrupted", "{summary}");
    let iterations = summary["iterations"].as_array().expect("iterations").len();
    assert!(
        iterations >= 2,
        "{test}: the iterations done are kept ({iterations})"
    );
    assert!(out.join("iter_001.png").exists() && out.join("truth.json").exists());
    let events = std::fs::read_to_string(out.join("events.jsonl")).expect("events.jsonl");
    for (i, line) in events.lines().enumerate() {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("line {i} torn: {e}: {line}"));
        assert!(v["event"].is_string(), "line {i}: {line}");
    }
    assert!(events.ends_with('\n'), "{test}: the last line is complete");
    assert!(
        events.contains("\"event\":\"finished\""),
        "{test}: the run's end is recorded"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn ctrl_c_stops_the_run_and_keeps_what_it_did() {
    interrupt_and_check("ctrl_c_stops_the_run_and_keeps_what_it_did", "INT", 130);
}

#[test]
fn sigterm_stops_the_run_and_keeps_what_it_did() {
    interrupt_and_check("sigterm_stops_the_run_and_keeps_what_it_did", "TERM", 143);
}

#[test]
fn an_output_folder_with_a_run_in_it_is_refused_before_any_work() {
    let out = scratch("exists");
    std::fs::create_dir_all(&out).expect("dir");
    std::fs::write(out.join("iter_003.png"), b"stale").expect("file");
    let t = Instant::now();
    let output = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(["run", "push_small", "--out"])
        .arg(&out)
        .output()
        .expect("sandservo runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "refused: {stderr}");
    assert!(stderr.contains("--overwrite"), "says how: {stderr}");
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "before the sand is built"
    );
    assert_eq!(
        std::fs::read(out.join("iter_003.png")).expect("kept"),
        b"stale"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn resume_keeps_a_finished_run_and_does_nothing() {
    let test = "resume_keeps_a_finished_run_and_does_nothing";
    let out = scratch("resume");
    let run = |extra: &[&str]| {
        run_command(&out, 1, extra)
            .output()
            .expect("sandservo runs")
    };
    let first = run(&[]);
    let stderr = String::from_utf8_lossy(&first.stderr);
    if !first.status.success() && skip(test, &stderr) {
        return;
    }
    assert!(first.status.success(), "{test}: {stderr}");
    let before = std::fs::read(out.join("summary.json")).expect("summary.json");
    let t = Instant::now();
    let again = run(&["--resume"]);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(again.status.success(), "{test}: {stdout}");
    assert!(stdout.contains("finished run"), "{test}: says so: {stdout}");
    assert!(
        t.elapsed() < Duration::from_secs(3),
        "{test}: before any work"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).expect("summary.json"),
        before,
        "{test}: the finished run is untouched"
    );
    // A resume that asks for another run (here a larger budget) is refused, naming what
    // differs, and the finished run stays as it was.
    let other = run_command(&out, 2, &["--resume"])
        .output()
        .expect("sandservo runs");
    let stderr = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success(), "{test}: another budget accepted");
    assert!(
        stderr.contains("holds a finished run of another set-up")
            && stderr.contains("termination.max_iterations: 1 recorded, 2 asked"),
        "{test}: names the difference: {stderr}"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).expect("summary.json"),
        before,
        "{test}: the finished run is untouched"
    );
    let _ = std::fs::remove_dir_all(&out);
}
