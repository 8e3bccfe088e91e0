//! `sandservo sweep`: parameter studies, run locally (one run per core), as one shard of a
//! Slurm array (`--shard I/N`), as an sbatch script (`sweep slurm`), merged (`sweep merge`).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use sandservo::controller::plant::interrupt::StopRequest;
use sandservo::controller::set_opencv_threads;
use sandservo::sweep::merge::{merge, write_outputs};
use sandservo::sweep::run::PlanChange;
use sandservo::sweep::{Outcome, Plan, Shard, Sweep, slurm};

const AFTER_HELP: &str = "\
A plan (TOML) names scenes, strategies, seeds and a [grid] (every combination) and/or
[[cases]] (a list) of overrides: any field of the params file (`roi.padding_px`,
`termination.relaxed_max_increase`) or of the scene under `scene.` (`scene.protocol.alpha`).
Every combination is one run in OUT/cells/ID/ (ID: a hash of the run as the plan describes
it: scene and params with the overrides, strategy, seed, budget, rule, model).
Finished cells are skipped, interrupted ones redone: rerun the same command to resume.
The resolved plan (scenes and params inlined) is kept as OUT/plan.json.

  sandservo sweep PLAN.toml [--out DIR] [--shard I/N] [--jobs J]
  sandservo sweep slurm PLAN.toml [--out DIR] [--shards N]   # writes DIR/sweep.sbatch
  sandservo sweep merge DIR                                  # sweep.csv/.parquet, table.*, sweep.html
  sandservo sweep list PLAN.toml                             # the cells and their ids

Example plans: sweeps/*.toml.";

/// Arguments of `sandservo sweep`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = AFTER_HELP,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct Args {
    /// What to do besides running the plan.
    #[command(subcommand)]
    pub action: Option<Action>,
    /// Running the plan.
    #[command(flatten)]
    pub run: RunArgs,
}

/// `sweep PLAN`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The plan: a TOML plan file, or a sweep folder's resolved `plan.json`.
    #[arg(required = true)]
    pub plan: Option<PathBuf>,
    /// The sweep folder (default: runs/sweep-NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only slice I of N of the cells (0 <= I < N), as one Slurm array task does.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Make every set-up afresh, without the set-up cache (`sandservo cache`).
    #[arg(long)]
    pub no_cache: bool,
}

/// The other actions.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// Write an sbatch array script (one shard per task) and say how to submit it.
    Slurm {
        /// The plan (TOML).
        plan: PathBuf,
        /// The sweep folder, on a file system the nodes share (default: runs/sweep-NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Array tasks (default: the plan's `slurm.shards`, else one per 8 cells).
        #[arg(long)]
        shards: Option<usize>,
        /// The sandservo binary the tasks run (default: this one).
        #[arg(long)]
        binary: Option<PathBuf>,
    },
    /// Merge a sweep folder's results into one table and the report.
    Merge {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// Print the plan's cells: id, scene, strategy, seed, setting.
    List {
        /// The plan.
        plan: PathBuf,
        /// Only this shard's.
        #[arg(long, value_name = "I/N")]
        shard: Option<Shard>,
    },
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    match &args.action {
        Some(Action::Slurm {
            plan,
            out,
            shards,
            binary,
        }) => write_script(plan, out.as_deref(), *shards, binary.as_deref()),
        Some(Action::Merge { dir }) => run_merge(dir),
        Some(Action::List { plan, shard }) => list(plan, shard.unwrap_or(Shard::ALL)),
        None => {
            let plan = args.run.plan.as_deref().context("the plan is missing")?;
            run_plan(plan, &args.run)
        }
    }
}

fn default_out(plan: &Plan) -> PathBuf {
    PathBuf::from("runs").join(format!("sweep-{}", plan.name))
}

fn list(path: &Path, shard: Shard) -> Result<()> {
    let plan = Plan::load(path)?;
    let sweep = Sweep::new(plan, Path::new("."))?;
    for cell in sweep.shard_cells(shard) {
        println!("{}  {}", cell.id, sweep.expansion.describe(cell));
    }
    Ok(())
}

fn run_plan(path: &Path, args: &RunArgs) -> Result<()> {
    let t0 = Instant::now();
    let plan = Plan::load(path)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(&plan));
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 || jobs > 256 {
        bail!("--jobs {jobs}: want 1 to 256");
    }
    let shard = args.shard.unwrap_or(Shard::ALL);
    plan.check_model()?;
    let mut sweep = Sweep::new(plan, &out)?;
    sweep.disk_cache = super::disk_cache(args.no_cache)?;
    // A task of `sweep slurm`'s script reads a resolved plan inside the folder and leaves the
    // folder's plan.json alone.
    let reads_own_plan = path.extension().is_some_and(|e| e == "json")
        && path
            .canonicalize()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .zip(out.canonicalize().ok())
            .is_some_and(|(a, b)| a == b);
    if !reads_own_plan {
        match sweep.write_plan()? {
            PlanChange::New | PlanChange::Same => {}
            PlanChange::Changed { kept, earlier } => eprintln!(
                "{}: holds an earlier plan of {earlier} cells; {kept} of them are in this one and \
                 are not redone (merge reports the others as not in the plan)",
                out.display()
            ),
        }
    }
    let cells = sweep.shard_cells(shard);
    let users = sweep.setup_users(shard);
    eprintln!(
        "sweep {}: shard {shard}: {} of {} cells, {jobs} at a time, into {}",
        sweep.plan.name,
        cells.len(),
        sweep.expansion.cells.len(),
        out.display()
    );
    set_opencv_threads(1)?;
    let stop = StopRequest::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(signal, stop.cell(), signal as usize)
            .context("installing the signal handlers")?;
    }
    let tally = Mutex::new(Tally::default());
    let run = |index: usize| {
        let (cell, users) = (&cells[index], users[index]);
        let outcome = sweep.run_cell(cell, shard, users, &stop, &mut |_| {});
        let what = format!("{} ({})", cell.id, sweep.expansion.describe(cell));
        let mut t = tally
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match outcome {
            Outcome::Skipped { skip_s, .. } => {
                t.skipped += 1;
                t.skip_s += skip_s;
                eprintln!("{what}: finished earlier, skipped");
            }
            Outcome::Done(r) => {
                t.done += 1;
                t.overhead_s
                    .push((r.cell_wall_s - r.experiment_wall_s).max(0.0));
                eprintln!(
                    "{what}: {} at k = {}, e {:.4} -> {:.4} (best {:.4}){}, {:.1} s{}",
                    r.row.termination,
                    r.row.k_end,
                    r.row.first_error,
                    r.row.final_error,
                    r.best_error,
                    r.row
                        .final_iou
                        .map_or(String::new(), |v| format!(", IoU {v:.3}")),
                    r.cell_wall_s,
                    if r.read_back { " (read back)" } else { "" }
                );
            }
            Outcome::Busy => {
                t.busy += 1;
                eprintln!("{what}: another process is running it, left to it");
            }
            Outcome::Interrupted => {
                t.interrupted += 1;
                eprintln!("{what}: interrupted; redone on the next run");
            }
            Outcome::Failed(e) => {
                t.failed.push(format!("{what}: {e}"));
                eprintln!("{what}: failed: {e}");
            }
        }
    };
    // Every worker takes cells from the queue until none is left (the queue picks so that no
    // worker waits on a set-up another is making while other work is free).
    let queue = sweep.queue(shard);
    super::in_joined_pool(jobs, || {
        rayon::broadcast(|_| {
            while let Some(ticket) = queue.next(sweep.setup_progress()) {
                run(ticket.index());
            }
        })
    })?;
    let t = tally.into_inner().unwrap_or_default();
    let wall = t0.elapsed().as_secs_f64();
    let mut overhead = t.overhead_s.clone();
    overhead.sort_by(f64::total_cmp);
    println!(
        "sweep {} shard {shard}: {} run, {} skipped (finished earlier; {:.1} ms each), {} busy, \
         {} interrupted, {} failed; {:.0} s wall{}",
        sweep.plan.name,
        t.done,
        t.skipped,
        if t.skipped > 0 {
            1000.0 * t.skip_s / t.skipped as f64
        } else {
            0.0
        },
        t.busy,
        t.interrupted,
        t.failed.len(),
        wall,
        if t.done > 0 {
            format!(
                ", {:.0} runs/hour, sweep layer {:.1} ms a run (median)",
                t.done as f64 / wall * 3600.0,
                1000.0 * overhead[overhead.len() / 2]
            )
        } else {
            String::new()
        }
    );
    if let Some(signal) = stop.requested() {
        eprintln!("interrupted (signal {signal}): finished cells are kept; rerun to resume");
        std::process::exit(128 + i32::try_from(signal).unwrap_or(0));
    }
    if !t.failed.is_empty() {
        bail!(
            "{} of {} cells failed (retried on the next run):\n{}",
            t.failed.len(),
            cells.len(),
            t.failed.join("\n")
        );
    }
    if t.busy > 0 {
        // Not an error of this process, but its shard is not done: say so in the exit status
        // (EX_TEMPFAIL), so that a Slurm task shows it.
        eprintln!(
            "{} cell(s) held by another process: rerun once it ends (a stale lock is released \
             when its process dies)",
            t.busy
        );
        std::process::exit(EXIT_BUSY);
    }
    if shard == Shard::ALL {
        println!("merge: sandservo sweep merge {}", out.display());
    }
    Ok(())
}

/// Exit status when cells were left to another process (`EX_TEMPFAIL`).
const EXIT_BUSY: i32 = 75;

#[derive(Debug, Default)]
struct Tally {
    done: usize,
    skipped: usize,
    skip_s: f64,
    busy: usize,
    interrupted: usize,
    failed: Vec<String>,
    overhead_s: Vec<f64>,
}

fn write_script(
    path: &Path,
    out: Option<&Path>,
    shards: Option<usize>,
    binary: Option<&Path>,
) -> Result<()> {
    let plan = Plan::load(path)?;
    let out = out.map_or_else(|| default_out(&plan), Path::to_path_buf);
    std::fs::create_dir_all(out.join(sandservo::sweep::run::LOGS_DIR))
        .with_context(|| format!("creating {}", out.display()))?;
    let out = out
        .canonicalize()
        .with_context(|| format!("resolving {}", out.display()))?;
    let binary = match binary {
        Some(b) => std::path::absolute(b).with_context(|| format!("--binary {}", b.display()))?,
        None => std::env::current_exe().context("finding this binary")?,
    };
    if !binary.is_file() {
        bail!("--binary {}: no such file", binary.display());
    }
    plan.check_model()?;
    let sweep = Sweep::new(plan, &out)?;
    if let PlanChange::Changed { kept, earlier } = sweep.write_plan()? {
        eprintln!(
            "{}: held an earlier plan of {earlier} cells, {kept} of them kept",
            out.display()
        );
    }
    // The tasks read a copy named by its content, so that a later `sweep` or `sweep slurm`
    // of an edited plan into this folder cannot change the slices of queued tasks.
    let plan_file = sweep.write_frozen_plan()?;
    let script = slurm::script(
        &sweep.plan,
        &sweep.expansion,
        shards,
        &binary,
        &plan_file,
        &out,
    )?;
    let script_path = out.join(sandservo::sweep::run::SCRIPT_FILE);
    sandservo::controller::shaping::write_atomic(&script_path, script.text.as_bytes())
        .with_context(|| format!("writing {}", script_path.display()))?;
    println!(
        "{}: {} cells in {} array tasks, each --time {} min, --mem {} MiB\nsubmit: sbatch {}\n\
         watch:  squeue --me\nmerge:  sandservo sweep merge {}",
        script_path.display(),
        sweep.expansion.cells.len(),
        script.shards,
        script.minutes_per_task,
        script.memory_mb,
        script_path.display(),
        out.display()
    );
    Ok(())
}

fn run_merge(dir: &Path) -> Result<()> {
    let merged = merge(dir)?;
    let files = write_outputs(dir, &merged)?;
    print!("{}", sandservo::policy_bench::format_table(&files.table));
    println!(
        "sweep {}: {} of {} cells merged into {} and {}; report {}",
        merged.plan,
        merged.results.len(),
        merged.cells,
        files.csv.display(),
        files.parquet.display(),
        files.html.display()
    );
    if let Some(t) = &merged.throughput {
        println!(
            "throughput: {} runs in {:.0} s, {:.1} runs/hour; median run {:.1} s; sweep layer \
             {:.1} ms a run (median), {:.1} ms at most",
            t.runs,
            t.span_s,
            t.runs_per_hour,
            t.median_experiment_s,
            1000.0 * t.median_overhead_s,
            1000.0 * t.max_overhead_s
        );
    }
    if !merged.not_in_plan.is_empty() {
        println!(
            "{} result(s) of cells not in the plan left out",
            merged.not_in_plan.len()
        );
    }
    let mut problems = Vec::new();
    for m in &merged.missing {
        problems.push(format!(
            "missing: {} ({}){}",
            m.id,
            m.what,
            m.failed
                .as_ref()
                .map_or(String::new(), |f| format!(": failed: {f}"))
        ));
    }
    for (id, wheres) in &merged.twice {
        problems.push(format!(
            "twice: {id} in {}",
            wheres
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" and ")
        ));
    }
    for u in &merged.unreadable {
        problems.push(format!("unreadable: {u}"));
    }
    if !problems.is_empty() {
        bail!(
            "the sweep is incomplete ({} missing, {} twice, {} unreadable):\n{}",
            merged.missing.len(),
            merged.twice.len(),
            merged.unreadable.len(),
            problems.join("\n")
        );
    }
    Ok(())
}
