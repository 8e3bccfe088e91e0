//! The controller built for the arm (`--features kinova`) over real ROS: a ROS master on
//! loopback (Debian's `rosmaster`), `sandservo-sim-driver` serving the simulator behind the
//! Kinova driver's topics and service, and `sandservo run --arm` for two pushes of
//! `push_small`. The sand moves, `e_k` is computed, and the command stream the driver
//! received (its bag) holds 100 ± 5 messages in every whole second. A camera that dies in the
//! middle of an action stops the arm (zero velocity) within 0.5 s and ends the run with an
//! error naming the camera.
//!
//! Skips when `rosmaster` is not installed, unless `SANDSERVO_REQUIRE_ROS=1` (CI).
#![cfg(feature = "kinova")]
// A stopped arm is sent exactly zero: commands are compared with it exactly on purpose.
#![allow(clippy::float_cmp)]

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sandservo::scenes::Scene;
use sandservo::sim_driver::Bag;

/// Kills a child process on drop (SIGTERM first, so the driver writes its bag).
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        terminate(&mut self.0);
    }
}

fn terminate(child: &mut Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn rosmaster_or_skip(test: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|p| p.join("rosmaster"))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var("SANDSERVO_REQUIRE_ROS").as_deref() != Ok("1"),
            "{test}: rosmaster not found and SANDSERVO_REQUIRE_ROS=1 (apt-get install python3-rosmaster)"
        );
        eprintln!("{test}: skipped: rosmaster not found (apt-get install python3-rosmaster)");
    }
    found
}

/// A ROS master on a free loopback port.
fn start_master(rosmaster: &Path, dir: &Path) -> (Killed, String) {
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let log = std::fs::File::create(dir.join("rosmaster.log")).expect("log");
    let child = Command::new(rosmaster)
        .args(["--core", "-p", &port.to_string()])
        .env("ROS_LOG_DIR", dir)
        .env("ROS_HOME", dir)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("rosmaster starts");
    let master = Killed(child);
    let t = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "rosmaster did not listen"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    (master, format!("http://127.0.0.1:{port}"))
}

/// The arm file for the simulated bench: push_small's robot and camera yaw, a box around the
/// whole sandbox.
fn arm_file(dir: &Path, master: &str, prefix: &str) -> PathBuf {
    let scene = Scene::builtin("push_small").expect("push_small");
    let robot = toml::to_string(&scene.robot).expect("robot as TOML");
    let text = format!(
        "{prefix}plant = \"kinova\"\nrobot_name = \"m1n6s200\"\ncamera_yaw_rad = {}\n\n[ros]\n\
         master_uri = \"{master}\"\n\n[robot]\n{robot}\n[safety]\n\
         box_min_m = [-2.0, -2.0, -0.01]\nbox_max_m = [2.0, 2.0, 0.5]\n",
        scene.camera.yaw_rad
    );
    let path = dir.join("arm.toml");
    std::fs::write(&path, text).expect("arm file");
    path
}

fn start_driver(dir: &Path, arm: &Path, extra: &[&str]) -> Killed {
    let log = std::fs::File::create(dir.join("driver.err")).expect("log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sandservo-sim-driver"))
        .arg("push_small")
        .arg("--arm")
        .arg(arm)
        .arg("--desired-out")
        .arg(dir.join("desired.png"))
        .arg("--bag")
        .arg(dir.join("bag.json"))
        .args(extra)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("the driver starts");
    let mut out = child.stdout.take().expect("stdout");
    let mut line = Vec::new();
    let mut byte = [0u8; 1];
    // `ready` once it serves (the set-up of push_small takes seconds).
    while !line.ends_with(b"ready\n") {
        match std::io::Read::read(&mut out, &mut byte) {
            Ok(1) => line.push(byte[0]),
            _ => {
                let status = child.wait();
                let err = std::fs::read_to_string(dir.join("driver.err")).unwrap_or_default();
                panic!("the driver exited before serving ({status:?}): {err}");
            }
        }
    }
    Killed(child)
}

fn controller(dir: &Path, arm: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sandservo"));
    c.arg("run")
        .arg("push_small")
        .arg("--arm")
        .arg(arm)
        .arg("--desired")
        .arg(dir.join("desired.png"))
        .args(["--max-iters", "2", "--termination", "budget", "--out"])
        .arg(out);
    c
}

fn run_controller(dir: &Path, arm: &Path, out: &Path) -> std::process::Output {
    controller(dir, arm, out)
        .output()
        .expect("the controller runs")
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
}

fn read_bag(dir: &Path, driver: Killed) -> Bag {
    drop(driver);
    let text = std::fs::read_to_string(dir.join("bag.json")).expect("the driver wrote its bag");
    serde_json::from_str(&text).expect("bag")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sandservo_ros_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A master, the arm file and a driver serving push_small, for one test.
struct Bench {
    dir: PathBuf,
    arm: PathBuf,
    driver: Killed,
    master: Killed,
}

impl Bench {
    /// `None` (skipped) without `rosmaster`. `arm_prefix` goes first in the arm file.
    fn start(test: &str, name: &str, driver_args: &[&str], arm_prefix: &str) -> Option<Bench> {
        let rosmaster = rosmaster_or_skip(test)?;
        let dir = temp_dir(name);
        let (master, uri) = start_master(&rosmaster, &dir);
        let arm = arm_file(&dir, &uri, arm_prefix);
        let driver = start_driver(&dir, &arm, driver_args);
        Some(Bench {
            dir,
            arm,
            driver,
            master,
        })
    }

    /// Stops the driver (it writes its bag), then the master.
    fn bag(self) -> Bag {
        let Bench {
            dir,
            driver,
            master,
            ..
        } = self;
        let bag = read_bag(&dir, driver);
        drop(master);
        bag
    }
}

#[test]
fn the_arm_build_shapes_the_simulated_sand_over_ros_at_100_hz() {
    let test = "the_arm_build_shapes_the_simulated_sand_over_ros_at_100_hz";
    let Some(bench) = Bench::start(test, "loop", &[], "") else {
        return;
    };
    let (dir, arm) = (bench.dir.clone(), bench.arm.clone());
    let out = dir.join("run");
    let run = run_controller(&dir, &arm, &out);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    let bag = bench.bag();

    // Two pushes, three errors, computed from the images the driver published.
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json"),
    )
    .expect("json");
    let errors: Vec<f64> = summary["errors"]
        .as_array()
        .expect("errors")
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert!(errors.iter().all(|e| (0.0..1.0).contains(e)), "{errors:?}");
    // The sand moved: I_3 differs from I_1 where the sand was pushed.
    let first = image::open(out.join("iter_001.png"))
        .expect("I_1")
        .to_rgb8();
    let last = image::open(out.join("iter_003.png"))
        .expect("I_3")
        .to_rgb8();
    let changed = first
        .pixels()
        .zip(last.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0.iter()).any(|(x, y)| x.abs_diff(*y) > 40))
        .count();
    assert!(
        changed > 500,
        "only {changed} px changed between I_1 and I_3"
    );

    // The stream, as received: 100 ± 5 messages in every whole second, and it moved the tool.
    let rates = bag.rate_per_second();
    assert!(rates.len() >= 5, "{} s of commands", rates.len());
    assert!(
        rates.iter().all(|r| (95..=105).contains(r)),
        "messages per second: {rates:?}"
    );
    assert!(bag.messages.iter().any(|m| m.command != [0.0; 4]));
    assert_eq!(bag.refused, 0);
}

#[test]
fn a_camera_that_dies_mid_action_stops_the_arm_within_half_a_second() {
    let test = "a_camera_that_dies_mid_action_stops_the_arm_within_half_a_second";
    // The camera dies once the tool is down at pushing height: in the middle of the first push.
    let Some(bench) = Bench::start(test, "camera", &["--camera-dies-below-m", "0.02"], "") else {
        return;
    };
    let (dir, arm) = (bench.dir.clone(), bench.arm.clone());
    let out = dir.join("run");
    let run = run_controller(&dir, &arm, &out);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the run must fail: {stderr}");
    assert!(stderr.contains("camera stopped"), "{stderr}");
    let bag = bench.bag();
    let died_s = bag.camera_died_s.expect("the camera died");
    let moving_after: Vec<f64> = bag
        .messages
        .iter()
        .filter(|m| m.t_s > died_s + 0.5 && m.command != [0.0; 4])
        .map(|m| m.t_s - died_s)
        .collect();
    assert!(
        moving_after.is_empty(),
        "non-zero commands {moving_after:?} s after the camera died"
    );
    assert!(
        bag.messages
            .iter()
            .any(|m| m.t_s < died_s && m.command != [0.0; 4]),
        "the arm was moving when the camera died"
    );
}

#[test]
fn ctrl_c_stops_the_arm_within_half_a_second() {
    let test = "ctrl_c_stops_the_arm_within_half_a_second";
    let Some(bench) = Bench::start(test, "sigint", &[], "") else {
        return;
    };
    let (dir, arm) = (bench.dir.clone(), bench.arm.clone());
    let mut run = controller(&dir, &arm, &dir.join("run"))
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("the controller starts");
    // Wait for I_1, then let the first push get going.
    let mut err = run.stderr.take().expect("stderr");
    let mut seen = Vec::new();
    let mut byte = [0u8; 1];
    while !String::from_utf8_lossy(&seen).contains("e_1 =") {
        match std::io::Read::read(&mut err, &mut byte) {
            Ok(1) => seen.push(byte[0]),
            _ => panic!(
                "the controller ended before I_1: {}",
                String::from_utf8_lossy(&seen)
            ),
        }
    }
    std::thread::sleep(Duration::from_millis(1500));
    let signalled_s = unix_now_s();
    let _ = Command::new("kill")
        .args(["-INT", &run.id().to_string()])
        .status();
    let status = run.wait().expect("the controller exits");
    assert!(!status.success(), "an interrupted run exits non-zero");
    let bag = bench.bag();
    let at = |m: &sandservo::sim_driver::BagEntry| bag.serving_since_unix_s + m.t_s;
    assert!(
        bag.messages
            .iter()
            .any(|m| at(m) < signalled_s && m.command != [0.0; 4]),
        "the arm was moving when Ctrl-C came"
    );
    let moving_after: Vec<f64> = bag
        .messages
        .iter()
        .filter(|m| at(m) > signalled_s + 0.5 && m.command != [0.0; 4])
        .map(|m| at(m) - signalled_s)
        .collect();
    assert!(
        moving_after.is_empty(),
        "moving {moving_after:?} s after Ctrl-C"
    );
}

#[test]
fn a_dry_run_publishes_nothing() {
    let test = "a_dry_run_publishes_nothing";
    let Some(bench) = Bench::start(test, "dry", &[], "dry_run = true\n") else {
        return;
    };
    let (dir, arm) = (bench.dir.clone(), bench.arm.clone());
    // The arm does not move, so the first leg times out (2 s here).
    let params = dir.join("params.json");
    std::fs::write(&params, r#"{"servo": {"leg_timeout_s": 2.0}}"#).expect("params");
    let run = controller(&dir, &arm, &dir.join("run"))
        .arg("--params")
        .arg(&params)
        .output()
        .expect("the controller runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(stderr.contains("dry run"), "{stderr}");
    let bag = bench.bag();
    assert!(
        bag.messages.is_empty(),
        "{} velocity messages reached the driver",
        bag.messages.len()
    );
}

/// `sandservo-arm`, the controller package's binary built without the simulator, beside
/// `sandservo` (CI builds it first: `cargo build -p sandservo-controller
/// --no-default-features --features kinova --bins`).
fn arm_binary(test: &str) -> Option<PathBuf> {
    let bin = Path::new(env!("CARGO_BIN_EXE_sandservo")).with_file_name("sandservo-arm");
    if bin.is_file() {
        return Some(bin);
    }
    assert!(
        std::env::var("SANDSERVO_REQUIRE_ROS").as_deref() != Ok("1"),
        "{test}: {} not built",
        bin.display()
    );
    eprintln!("{test}: skipped: {} not built", bin.display());
    None
}

#[test]
fn the_simulator_free_arm_binary_runs_the_same_loop() {
    let test = "the_simulator_free_arm_binary_runs_the_same_loop";
    let Some(bin) = arm_binary(test) else {
        return;
    };
    let Some(bench) = Bench::start(test, "armbin", &[], "") else {
        return;
    };
    let (dir, arm) = (bench.dir.clone(), bench.arm.clone());
    let out = dir.join("run");
    let run = Command::new(bin)
        .arg("push_small")
        .arg("--arm")
        .arg(&arm)
        .arg("--desired")
        .arg(dir.join("desired.png"))
        .args(["--max-iters", "1", "--termination", "budget", "--out"])
        .arg(&out)
        .output()
        .expect("sandservo-arm runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("e_k: "), "{stdout}");
    let bag = bench.bag();
    assert!(bag.messages.iter().any(|m| m.command != [0.0; 4]));
    assert!(out.join("summary.json").is_file() && out.join("iter_002.png").is_file());
}
