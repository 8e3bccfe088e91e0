//! `sandservo suite paper`: the paper's experiments in one command, with the suite report.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use sandservo::policy_bench::format_table;
use sandservo::suite;

const AFTER_HELP: &str = "\
`paper`: the paper's 15 experiments per seed, in parallel, one per core by default: the
pushing experiments (the C, the E and the Σ, issue 11's letter scenes, each with the maximum,
average and learned strategies), the tapping experiments tap_1..3 and the push+tap
experiments pt_1..3. Each run goes into OUT/SCENE/STRATEGY-sSEED with its own report, then
OUT/suite.html: the paper's pushing figure (e_k per shape and strategy), the tapping curves
(e_k and the ground-truth height error), the push+tap curves, the aggregate e_k over the nine
setups (the paper's last figure), the final errors, and each of the paper's findings next to
the testbed's with a verdict. Also OUT/table.* and OUT/runs.csv as `bench-policies` writes
them. Finished runs are read back, so an interrupted suite resumes.";

/// Which suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SuiteName {
    /// The paper's experiments.
    Paper,
}

/// Arguments of `sandservo suite`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// The suite.
    #[arg(value_enum)]
    pub suite: SuiteName,
    /// Seeds 1..=N.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Experiments at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Iteration budget K (default: each scene's, 15 pushes on the letters).
    #[arg(long)]
    pub max_iters: Option<u32>,
    /// Other pushing scenes in place of the letters (built-in names or TOML paths,
    /// comma-separated): a quick suite on small scenes (`none`: no pushing experiment).
    #[arg(long, value_delimiter = ',')]
    pub push_scenes: Vec<String>,
    /// Other tapping scenes in place of tap_1..3 (`none`: no tapping experiment).
    #[arg(long, value_delimiter = ',')]
    pub tap_scenes: Vec<String>,
    /// Other push+tap scenes in place of pt_1..3 (`none`: no push+tap experiment).
    #[arg(long, value_delimiter = ',')]
    pub push_tap_scenes: Vec<String>,
    /// Controller parameters as JSON (any subset of `Params`).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// The learned strategy's model (default: the shipped one).
    #[arg(long, value_name = "MODEL.safetensors")]
    pub model: Option<PathBuf>,
    /// The suite's folder.
    #[arg(long, default_value = "runs/suite-paper")]
    pub out: PathBuf,
    /// Make every set-up afresh, without the set-up cache (`sandservo cache`).
    #[arg(long)]
    pub no_cache: bool,
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    let SuiteName::Paper = args.suite;
    if args.seeds == 0 || args.seeds > 1000 {
        bail!("--seeds {}: want 1 to 1000", args.seeds);
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 || jobs > 256 {
        bail!("--jobs {jobs}: want 1 to 256");
    }
    let mut scenes = suite::paper_scenes()?;
    for (flag, names, list) in [
        ("--push-scenes", &args.push_scenes, &mut scenes.push),
        ("--tap-scenes", &args.tap_scenes, &mut scenes.tap),
        (
            "--push-tap-scenes",
            &args.push_tap_scenes,
            &mut scenes.push_tap,
        ),
    ] {
        if names.is_empty() {
            continue;
        }
        *list = if names.len() == 1 && names[0] == "none" {
            Vec::new()
        } else {
            names
                .iter()
                .map(|n| sandservo::beds::load(n).with_context(|| format!("{flag}: scene `{n}`")))
                .collect::<Result<_>>()?
        };
    }
    for scene in scenes
        .push
        .iter_mut()
        .chain(&mut scenes.tap)
        .chain(&mut scenes.push_tap)
    {
        if let Some(k) = args.max_iters {
            scene.protocol.max_iterations = k;
        }
        scene
            .validate(std::path::Path::new(&format!("--flags for {}", scene.name)))
            .context("suite flags")?;
    }
    let groups = scenes.groups();
    let bench = scenes.bench(suite::SuiteRuns {
        seeds: (1..=args.seeds).collect(),
        params: super::read_params(args.params.as_deref())?,
        max_iterations: args.max_iters,
        model: args.model.clone(),
        out: args.out.clone(),
        disk_cache: super::disk_cache(args.no_cache)?,
    });
    let started = std::time::Instant::now();
    let (_lock, rows, failures, stop) = super::bench_policies::run_all(&bench, "suite", jobs)?;
    let table = bench.write_tables(&rows)?;
    if let Some(signal) = stop.requested() {
        eprintln!("interrupted (signal {signal}): the finished runs are kept; rerun to resume");
        std::process::exit(128 + i32::try_from(signal).unwrap_or(0));
    }
    if !failures.is_empty() {
        bail!(
            "{} of {} runs failed (no suite report):\n{}",
            failures.len(),
            bench.cells().len(),
            failures.join("\n")
        );
    }
    let data = suite::write_suite_report(&bench, &groups, table)?;
    print!("{}", format_table(&data.table));
    for f in &data.findings {
        let verdict = match f.agrees {
            Some(true) => "agrees",
            Some(false) => "DISAGREES",
            None => "not measured",
        };
        println!("[{verdict}] {}\n    {}", f.paper, f.testbed);
    }
    println!(
        "suite report: {} ({} runs, {:.0} s wall)",
        bench.out.join("suite.html").display(),
        rows.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
