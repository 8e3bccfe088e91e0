//! `sandservo bench-policies`: push strategies against each other on scenes over seeds, in
//! parallel, as a table (terminal, CSV, HTML).

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use sandservo::controller::plant::interrupt::StopRequest;
use sandservo::controller::set_opencv_threads;
use sandservo::policy_bench::{CellResult, PolicyBench, format_table};
use sandservo::scenes::{PushStrategy, TerminationRule};

const AFTER_HELP: &str = "\
Runs every (scene, strategy, seed) as a whole experiment (as `sandservo run`), one per core by
default, each into OUT/SCENE/STRATEGY-sSEED with its own report; a folder that already holds a
finished run is read back instead of run again (an interrupted benchmark resumes). Then writes
OUT/runs.csv (one row per run), OUT/table.csv, OUT/table.json and OUT/table.html (mean ± std
over seeds per scene and strategy of the final e_k, the iterations to termination, the final
ground-truth IoU and heightmap RMS error, the plant and wall time), and prints the table.
Ctrl-C stops the running experiments cleanly.";

/// Arguments of `sandservo bench-policies`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Scenes: built-in names or TOML paths, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "push_c")]
    pub scenes: Vec<String>,
    /// Push strategies, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PushStrategy::Max, PushStrategy::Average, PushStrategy::Learned])]
    pub strategies: Vec<PushStrategy>,
    /// Seeds 1..=N.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Experiments at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Iteration budget K (default: each scene's).
    #[arg(long)]
    pub max_iters: Option<u32>,
    /// Termination rule (default: each scene's).
    #[arg(long, value_enum)]
    pub termination: Option<TerminationRule>,
    /// Controller parameters as JSON (any subset of `Params`).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// The learned strategy's model (default: the shipped one).
    #[arg(long, value_name = "MODEL.safetensors")]
    pub model: Option<PathBuf>,
    /// The benchmark's folder.
    #[arg(long, default_value = "runs/bench-policies")]
    pub out: PathBuf,
    /// Make every set-up afresh, without the set-up cache (`sandservo cache`).
    #[arg(long)]
    pub no_cache: bool,
}

/// Most seeds a benchmark may ask for (bounds a typo's run time).
const MAX_SEEDS: u64 = 1000;

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    if args.seeds == 0 || args.seeds > MAX_SEEDS {
        bail!("--seeds {}: want 1 to {MAX_SEEDS}", args.seeds);
    }
    if args.strategies.is_empty() || args.scenes.is_empty() {
        bail!("--scenes and --strategies need at least one each");
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 || jobs > 256 {
        bail!("--jobs {jobs}: want 1 to 256");
    }
    let mut scenes = Vec::new();
    for name in &args.scenes {
        let mut scene = sandservo::beds::load(name).with_context(|| format!("scene `{name}`"))?;
        if let Some(k) = args.max_iters {
            scene.protocol.max_iterations = k;
        }
        scene
            .validate(std::path::Path::new(&format!("--flags for {name}")))
            .context("bench-policies flags")?;
        scenes.push(scene);
    }
    let bench = PolicyBench {
        scenes,
        strategies: args.strategies.clone(),
        scene_strategies: Default::default(),
        seeds: (1..=args.seeds).collect(),
        params: super::read_params(args.params.as_deref())?,
        max_iterations: args.max_iters,
        termination: args.termination,
        model: args.model.clone(),
        out: args.out.clone(),
        setups: Default::default(),
        disk_cache: super::disk_cache(args.no_cache)?,
    };
    let (_lock, rows, failures, stop) = run_all(&bench, "bench-policies", jobs)?;
    let table = bench.write_tables(&rows)?;
    print!("{}", format_table(&table));
    println!(
        "tables: {} (runs.csv, table.csv, table.json, table.html)",
        bench.out.display()
    );
    if let Some(signal) = stop.requested() {
        eprintln!("interrupted (signal {signal}): the finished runs are kept and tabulated");
        std::process::exit(128 + i32::try_from(signal).unwrap_or(0));
    }
    if !failures.is_empty() {
        bail!(
            "{} of {} runs failed:\n{}",
            failures.len(),
            bench.cells().len(),
            failures.join("\n")
        );
    }
    Ok(())
}

/// Runs every cell of `bench`, `jobs` at a time, with a bar per running experiment, an
/// overall bar and a line per finished run; Ctrl-C / SIGTERM stop the running ones cleanly.
/// Returns the finished runs' rows, the failures, and the stop request (to tell whether a
/// signal came).
pub fn run_all(
    bench: &PolicyBench,
    kind: &str,
    jobs: usize,
) -> Result<(
    sandservo::controller::shaping::FolderLock,
    Vec<sandservo::policy_bench::RunRow>,
    Vec<String>,
    StopRequest,
)> {
    bench.validate()?;
    // One writer per folder, and only its own files in it (held until the caller has
    // written the tables).
    let lock = sandservo::controller::shaping::open_command_folder(&bench.out, kind)
        .with_context(|| format!("--out {}", bench.out.display()))?;
    set_opencv_threads(1)?;
    let stop = StopRequest::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(signal, stop.cell(), signal as usize)
            .context("installing the signal handlers")?;
    }
    let cells = bench.cells();
    let multi = MultiProgress::new();
    let overall = multi.add(ProgressBar::new(cells.len() as u64));
    overall.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} runs [{elapsed} < {eta}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let failures = Mutex::new(Vec::new());
    // One line per finished run: above the bars on a terminal, plain lines in a log.
    let line = |text: String| {
        if multi.is_hidden() {
            eprintln!("{text}");
        } else {
            let _ = multi.println(text);
        }
    };
    let queue = bench.queue();
    let run = |index: usize| {
        let cell = &cells[index];
        let dir = bench.cell_dir(cell);
        let bar = multi.insert_before(&overall, ProgressBar::new_spinner());
        bar.set_style(
            ProgressStyle::with_template("  {spinner} {prefix} {msg} [{elapsed}]")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_prefix(dir.display().to_string());
        bar.set_message("setting up");
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        let result = bench.run_cell(cell, &stop, &mut |record| {
            bar.set_message(format!("e_{} = {:.3}", record.k, record.error));
        });
        bar.finish_and_clear();
        multi.remove(&bar);
        overall.inc(1);
        match result {
            CellResult::Done { row, resumed } => {
                line(format!(
                    "{}: {} at k = {}, e {:.4} -> {:.4}{}{}",
                    dir.display(),
                    row.termination,
                    row.k_end,
                    row.first_error,
                    row.final_error,
                    row.final_iou
                        .map_or(String::new(), |v| format!(", IoU {v:.3}")),
                    if resumed { " (finished earlier)" } else { "" }
                ));
                Some(row)
            }
            CellResult::Failed { dir, error } => {
                line(format!("{}: failed: {error}", dir.display()));
                if let Ok(mut f) = failures.lock() {
                    f.push(format!("{}: {error}", dir.display()));
                }
                None
            }
        }
    };
    // Every worker of the pool takes cells from the queue until none is left (the queue picks
    // so that no worker waits on another's set-up while other work is free).
    let per_worker = super::in_joined_pool(jobs, || {
        rayon::broadcast(|_| {
            let mut rows = Vec::new();
            while let Some(ticket) = queue.next(&bench.setups) {
                if let Some(row) = run(ticket.index()) {
                    rows.push((ticket.index(), row));
                }
            }
            rows
        })
    })?;
    // The rows in the benchmark's cell order, whichever worker ran them.
    let mut rows: Vec<_> = per_worker.into_iter().flatten().collect();
    rows.sort_by_key(|(index, _)| *index);
    let rows: Vec<_> = rows.into_iter().map(|(_, row)| row).collect();
    overall.finish_and_clear();
    let failures = failures.into_inner().unwrap_or_default();
    Ok((lock, rows, failures, stop))
}
