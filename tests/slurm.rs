//! `sandservo sweep slurm` on a real single-node Slurm (Debian's slurm-wlm and munge, started
//! on localhost by scripts/slurm-local.sh with a generated minimal slurm.conf): a 4-task
//! array of tiny runs, submitted with the generated script, waited for, merged, every cell
//! present exactly once; then one task killed mid-run, the merge reports its cell missing,
//! the script resubmitted, and the resume completes that cell without redoing the others.
//!
//! Needs root and the Slurm tools; skips with a message otherwise, unless
//! `SANDSERVO_REQUIRE_SLURM=1` (CI), where it fails.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use sandservo::sweep::run::CellRecord;

mod common;

/// CI sets this to 1: the test fails instead of skipping when Slurm cannot be started.
const ENV_REQUIRE_SLURM: &str = "SANDSERVO_REQUIRE_SLURM";

/// The private cluster; stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Result<Cluster, String> {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
        let o = Command::new("bash")
            .arg(&script)
            .arg("start")
            .arg(dir)
            .output()
            .map_err(|e| format!("running {}: {e}", script.display()))?;
        if !o.status.success() {
            return Err(format!(
                "{} start failed: {}{}",
                script.display(),
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            ));
        }
        Ok(Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
        })
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn output(&self, program: &str, args: &[&str]) -> Output {
        self.command(program)
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("{program}: {e}"))
    }

    fn submit(&self, script: &Path) -> String {
        let o = self
            .command("sbatch")
            .arg("--parsable")
            .arg(script)
            .output()
            .expect("sbatch");
        assert!(o.status.success(), "sbatch: {}", common::output_text(&o));
        String::from_utf8_lossy(&o.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string()
    }

    /// Waits until no task of `job` is pending or running; returns each task's final state.
    fn wait(&self, job: &str, limit: Duration) -> BTreeMap<String, String> {
        let t0 = Instant::now();
        loop {
            let o = self.output("squeue", &["-h", "-j", job, "-o", "%i %T"]);
            let queued = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if o.status.success() && queued.is_empty() {
                break;
            }
            assert!(
                t0.elapsed() < limit,
                "job {job} still queued after {limit:?}: {queued}"
            );
            std::thread::sleep(Duration::from_millis(500));
        }
        // Finished jobs stay in the controller for MinJobAge (the cluster has no accounting
        // database for sacct).
        let o = self.output("scontrol", &["show", "job", job, "-o"]);
        assert!(o.status.success(), "scontrol: {}", common::output_text(&o));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| {
                let field = |name: &str| {
                    l.split_whitespace()
                        .find_map(|f| f.strip_prefix(name).map(str::to_string))
                };
                Some((field("ArrayTaskId=")?, field("JobState=")?))
            })
            .collect()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
        let _ = Command::new("bash")
            .arg(script)
            .arg("stop")
            .arg(&self.dir)
            .output();
    }
}

/// Four cells of push_small: two seeds x two ROI paddings, `k` pushes each.
fn plan(pushes: u32) -> String {
    format!(
        r#"
name = "slurm-test"
scenes = ["push_small"]
strategies = ["max"]
seeds = [1, 2]
max_iterations = {pushes}
termination = "budget"
[grid]
"roi.padding_px" = [5, 20]
[slurm]
minutes_per_run = 3
memory_per_run_mb = 1024
"#
    )
}

/// `sweep slurm` of the plan of `pushes` pushes into `dir/out`, in 4 tasks; the folder.
fn write_script(dir: &Path, pushes: u32, out: &str) -> PathBuf {
    std::fs::write(dir.join("plan.toml"), plan(pushes)).expect("plan");
    let args = ["sweep", "slurm", "plan.toml", "--out", out, "--shards", "4"];
    let o = common::sandservo_in(dir, &args);
    let text = common::output_text(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("4 cells in 4 array tasks"), "{text}");
    dir.join(out).canonicalize().expect("sweep folder")
}

fn cluster_or_skip(dir: &Path) -> Option<Cluster> {
    let required = std::env::var(ENV_REQUIRE_SLURM).is_ok_and(|v| v == "1");
    let why = if Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() != "0")
    {
        Some("not root (slurmd runs jobs as their user)".to_string())
    } else {
        match Cluster::start(&dir.join("cluster")) {
            Ok(c) => return Some(c),
            Err(e) => Some(e),
        }
    };
    let why = why.unwrap_or_default();
    if required {
        panic!("Slurm is required ({ENV_REQUIRE_SLURM}=1) but: {why}");
    }
    eprintln!(
        "skipped: no single-node Slurm: {why} (scripts/setup.sh installs slurm-wlm and munge)"
    );
    None
}

#[test]
fn a_sweep_runs_as_a_slurm_array_merges_complete_and_resumes_a_killed_task() {
    let dir = std::env::temp_dir().join(format!("sandservo-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    let Some(cluster) = cluster_or_skip(&dir) else {
        return;
    };

    // 1. A 4-task array of tiny runs, submitted with the generated script.
    let first = write_script(&dir, 1, "first");
    let job = cluster.submit(&first.join("sweep.sbatch"));
    let states = cluster.wait(&job, Duration::from_secs(300));
    assert_eq!(states.len(), 4, "{states:?}");
    assert!(states.values().all(|s| s == "COMPLETED"), "{states:?}");
    for task in 0..4 {
        let log = first.join("logs").join(format!("{job}_{task}.out"));
        let log =
            std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        assert!(
            log.contains(&format!("shard {task}/4: 1 of 4 cells")),
            "task {task}: {log}"
        );
    }
    let o = common::sandservo_in(&dir, &["sweep", "merge", "first"]);
    assert!(o.status.success(), "merge: {}", common::output_text(&o));
    let merged: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(first.join("merge.json")).expect("merge.json"),
    )
    .expect("json");
    assert_eq!(merged["cells"], 4);
    assert_eq!(merged["missing"].as_array().map(Vec::len), Some(0));
    assert_eq!(merged["twice"].as_object().map(|o| o.len()), Some(0));
    let csv = std::fs::read_to_string(first.join("sweep.csv")).expect("csv");
    let ids: std::collections::BTreeSet<&str> = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').next())
        .collect();
    assert_eq!(csv.lines().count() - 1, 4);
    assert_eq!(ids.len(), 4, "every cell exactly once");
    let shards: std::collections::BTreeSet<String> = common::sweep_results(&first)
        .values()
        .map(|(r, _)| r.shard.clone())
        .collect();
    assert_eq!(shards.len(), 4, "each task ran its own cell: {shards:?}");

    // 2. Kill one task mid-run, resubmit, resume.
    let second = write_script(&dir, 6, "second");
    let job = cluster.submit(&second.join("sweep.sbatch"));
    // The victim: task 0's cell, once its run has made its first push.
    let o = common::sandservo_in(
        &dir,
        &["sweep", "list", "second/plan.json", "--shard", "0/4"],
    );
    let victim = String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .next()
        .expect("task 0's cell")
        .to_string();
    let events = second.join("cells").join(&victim).join("run/events.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&events)
        .map_or(0, |t| t.matches("\"event\":\"observed\"").count())
        < 2
    {
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "task 0 never got going: {}",
            std::fs::read_to_string(second.join("logs").join(format!("{job}_0.out")))
                .unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = cluster.output("scancel", &[&format!("{job}_0")]);
    assert!(o.status.success(), "scancel: {}", common::output_text(&o));
    let states = cluster.wait(&job, Duration::from_secs(300));
    assert_eq!(
        states.get("0").map(String::as_str),
        Some("CANCELLED"),
        "{states:?}"
    );
    let before = common::sweep_results(&second);
    assert_eq!(before.len(), 3, "the other three finished");
    assert!(!before.contains_key(&victim));
    let o = common::sandservo_in(&dir, &["sweep", "merge", "second"]);
    assert!(!o.status.success(), "an incomplete merge fails");
    assert!(
        common::output_text(&o).contains(&format!("missing: {victim}")),
        "{}",
        common::output_text(&o)
    );

    let again = cluster.submit(&second.join("sweep.sbatch"));
    let states = cluster.wait(&again, Duration::from_secs(300));
    assert!(states.values().all(|s| s == "COMPLETED"), "{states:?}");
    let after = common::sweep_results(&second);
    assert_eq!(after.len(), 4);
    for (id, (_, bytes)) in &before {
        assert_eq!(&after[id].1, bytes, "cell {id} was redone");
    }
    assert_eq!(after[&victim].0.attempts, 2, "the killed cell ran again");
    let record: CellRecord = serde_json::from_str(
        &std::fs::read_to_string(second.join("cells").join(&victim).join("cell.json"))
            .expect("cell.json"),
    )
    .expect("record");
    assert_eq!(record.attempts, 2);
    for task in 1..4 {
        let log = std::fs::read_to_string(second.join("logs").join(format!("{again}_{task}.out")))
            .expect("log");
        assert!(
            log.contains("0 run, 1 skipped"),
            "task {task} redid work: {log}"
        );
    }
    let o = common::sandservo_in(&dir, &["sweep", "merge", "second"]);
    assert!(
        o.status.success(),
        "merge after the resume: {}",
        common::output_text(&o)
    );
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
