//! Policy benchmarks: every (scene, strategy, seed) cell run as a whole experiment, in
//! parallel (one run per core by default), then a table of mean ± std over seeds per scene
//! and strategy: final `e_k`, iterations to termination, ground-truth IoU and heightmap RMS
//! error, simulated and wall time. Written as `runs.csv` (one row per run), `table.csv` and
//! `table.html`; each run keeps its own folder and report under `OUT/SCENE/STRATEGY-sSEED`.
//!
//! A cell whose folder holds a finished run is not run again: its record is read back, so an
//! interrupted benchmark resumes where it stopped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, PoisonError, TryLockError};

use anyhow::{Context, Result, bail};
use sandservo_controller::Params;
use sandservo_controller::plant::interrupt::StopRequest;
use sandservo_controller::shaping::{
    ExistingOutput, IterationRecord, OutputFolder, RunOptions, RunSummary, prepare_output_folder,
    write_atomic,
};
use sandservo_scenes::{PushStrategy, Scene, TerminationRule};
use serde::{Deserialize, Serialize};

use crate::experiment::{Experiment, SharedBed, SharedSetup, folder_name};
use crate::report::{self, serde_name};
use crate::schedule::{CellQueue, QueuedCell};
use crate::truth::TruthRecord;
use sandservo_sim::SimConfig;
use sandservo_sim::scenario::SettledBed;

const TABLE_TEMPLATE: &str = include_str!("report/policy_table.html");

/// One cell of the benchmark.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cell {
    /// Index of the scene in [`PolicyBench::scenes`].
    pub scene: usize,
    /// The push strategy.
    pub strategy: PushStrategy,
    /// The seed (packing, camera noise, controller draws).
    pub seed: u64,
}

/// What to benchmark.
#[derive(Debug)]
pub struct PolicyBench {
    /// The scenes (validated).
    pub scenes: Vec<Scene>,
    /// The push strategies.
    pub strategies: Vec<PushStrategy>,
    /// Scenes (by name) that run with these strategies in place of [`Self::strategies`]:
    /// a tapping scene, where the push strategy changes nothing, runs with one. Each must be
    /// one of `strategies`, so that the table keeps one column order.
    pub scene_strategies: BTreeMap<String, Vec<PushStrategy>>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Controller parameters.
    pub params: Params,
    /// Iteration budget (default: each scene's).
    pub max_iterations: Option<u32>,
    /// Termination rule (default: each scene's).
    pub termination: Option<TerminationRule>,
    /// The learned strategy's model (default: the shipped one).
    pub model: Option<PathBuf>,
    /// The benchmark's folder.
    pub out: PathBuf,
    /// Set-ups shared by the cells of one scene and seed (made once per pair: the strategies
    /// start from the same settled sand and `I*`).
    pub setups: SetupCache,
    /// The set-up cache on disk (`None`: `--no-cache`).
    pub disk_cache: Option<Arc<sandservo_sim::cache::DiskCache>>,
}

/// The set-ups of a benchmark's (scene, seed) pairs, each made by the first cell that needs it
/// and dropped once the last cell of its pair has taken it, and the settled beds that several
/// pairs share (the letters of one seed settle into one bed), each dropped once the last pair
/// sharing it has taken it and its set-ups are gone. `K` names a pair: the scene's index and
/// the seed in a benchmark, the SHA-256 of what the set-up depends on and the seed in a sweep.
#[derive(Debug)]
pub struct SetupCache<K = (usize, u64)> {
    slots: std::sync::Mutex<BTreeMap<K, SetupSlot>>,
    beds: std::sync::Mutex<BTreeMap<String, BedSlot>>,
    /// Each pair's bed and how many pairs share it, worked out once by the benchmark
    /// ([`PolicyBench::bed_share`]).
    bed_plan: std::sync::OnceLock<BTreeMap<K, BedShare>>,
}

impl<K> Default for SetupCache<K> {
    fn default() -> Self {
        Self {
            slots: std::sync::Mutex::new(BTreeMap::new()),
            beds: std::sync::Mutex::new(BTreeMap::new()),
            bed_plan: std::sync::OnceLock::new(),
        }
    }
}

/// A settled bed and how many of the pairs sharing it have yet to take it.
#[derive(Debug)]
struct BedSlot {
    pairs_left: usize,
    bed: Arc<SharedBed>,
}

/// Which settled bed a pair's set-up starts from: the bed's key
/// (`scenario::SettledBed::key_for`) and how many pairs of the benchmark share it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BedShare {
    /// The bed's key.
    pub key: String,
    /// The pairs (scene, seed) whose scenes settle into it.
    pub pairs: usize,
}

/// How many pairs settle into each bed, from each pair and its bed's key (a pair listed more
/// than once counts once): what a [`BedShare`] counts.
pub fn pairs_per_bed<K: Ord>(
    pairs: impl IntoIterator<Item = (K, String)>,
) -> BTreeMap<String, usize> {
    let distinct: BTreeMap<K, String> = pairs.into_iter().collect();
    let mut count = BTreeMap::new();
    for bed in distinct.into_values() {
        *count.entry(bed).or_default() += 1;
    }
    count
}

/// One (scene, seed) pair's set-up and how many of its cells have yet to take it.
#[derive(Debug)]
struct SetupSlot {
    users_left: usize,
    setup: Arc<SharedSetup>,
}

impl<K: Ord + Clone> SetupCache<K> {
    /// The slot of the pair `key`; `users` is how many cells the pair has. Every cell of the
    /// pair takes it once, finished or not, so that the last one frees it.
    ///
    /// `bed` names the settled bed the pair shares with other pairs (`None`: it settles its
    /// own); the pair takes the bed once, with its slot.
    pub fn take(&self, key: &K, users: usize, bed: Option<&BedShare>) -> Arc<SharedSetup> {
        let mut slots = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        let slot = slots.entry(key.clone()).or_insert_with(|| SetupSlot {
            users_left: users,
            setup: Arc::new(SharedSetup {
                setup: Default::default(),
                bed: bed.filter(|b| b.pairs > 1).map(|b| self.take_bed(b)),
            }),
        });
        slot.users_left = slot.users_left.saturating_sub(1);
        let setup = Arc::clone(&slot.setup);
        if slot.users_left == 0 {
            slots.remove(key);
        }
        setup
    }
}

impl<K: Ord> crate::schedule::SetupProgress<K> for SetupCache<K> {
    fn setup_made(&self, pair: &K) -> bool {
        let slots = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        slots
            .get(pair)
            .is_some_and(|slot| holds_some(&slot.setup.setup))
    }

    fn bed_settled(&self, bed: &str) -> bool {
        let beds = self.beds.lock().unwrap_or_else(PoisonError::into_inner);
        beds.get(bed).is_some_and(|slot| holds_some(&slot.bed))
    }
}

/// Whether `m` holds a value; `false` while someone holds it (it is being made).
fn holds_some<T>(m: &std::sync::Mutex<Option<T>>) -> bool {
    match m.try_lock() {
        Ok(v) => v.is_some(),
        Err(TryLockError::Poisoned(p)) => p.into_inner().is_some(),
        Err(TryLockError::WouldBlock) => false,
    }
}

impl<K> SetupCache<K> {
    fn take_bed(&self, share: &BedShare) -> Arc<SharedBed> {
        let mut beds = self.beds.lock().unwrap_or_else(PoisonError::into_inner);
        let slot = beds.entry(share.key.clone()).or_insert_with(|| BedSlot {
            pairs_left: share.pairs,
            bed: Arc::default(),
        });
        slot.pairs_left = slot.pairs_left.saturating_sub(1);
        let bed = Arc::clone(&slot.bed);
        if slot.pairs_left == 0 {
            beds.remove(&share.key);
        }
        bed
    }
}

/// One run's figures (a row of `runs.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// Scene name.
    pub scene: String,
    /// Push strategy.
    pub strategy: String,
    /// Seed.
    pub seed: u64,
    /// How the run ended (`max_iterations`, `strict`, `aborted`, ...).
    pub termination: String,
    /// The iteration `k` it ended at.
    pub k_end: u32,
    /// Actions made.
    pub actions: usize,
    /// `e_1` (NaN, written `null`, when the run observed nothing).
    #[serde(deserialize_with = "nan_if_null")]
    pub first_error: f64,
    /// The last `e_k` (NaN, written `null`, when the run observed nothing).
    #[serde(deserialize_with = "nan_if_null")]
    pub final_error: f64,
    /// Ground-truth IoU with the desired state after the last action.
    pub final_iou: Option<f64>,
    /// Ground-truth heightmap RMS error to the desired state after the last action, mm.
    pub final_height_rms_mm: Option<f64>,
    /// The same at the shape scale (10 mm box means), mm.
    #[serde(default)]
    pub final_shape_rms_mm: Option<f64>,
    /// Plant seconds of the loop.
    pub sim_s: f64,
    /// Wall seconds: set-up plus loop.
    pub wall_s: f64,
}

impl RunRow {
    /// The row of a run's record and ground truth.
    pub fn new(summary: &RunSummary, truth: Option<&TruthRecord>) -> Self {
        RunRow {
            scene: summary.scene.clone(),
            strategy: serde_name(&summary.strategy),
            seed: summary.seed,
            termination: serde_name(&summary.termination.rule),
            k_end: summary.termination.k,
            actions: summary.actions.len(),
            first_error: summary.errors.first().copied().unwrap_or(f64::NAN),
            final_error: summary.errors.last().copied().unwrap_or(f64::NAN),
            final_iou: truth.and_then(|t| t.iou_final),
            final_height_rms_mm: truth.and_then(|t| t.height_rms_mm_per_iteration.last().copied()),
            final_shape_rms_mm: truth.and_then(|t| t.shape_rms_mm_per_iteration.last().copied()),
            sim_s: summary.sim_secs,
            wall_s: summary.wall_secs + truth.map_or(0.0, |t| t.setup_wall_secs),
        }
    }
}

/// Reads a number that JSON holds as `null` when it was NaN (serde_json writes NaN so, and
/// would not read it back as a number).
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Mean and standard deviation (sample, `n - 1`; 0 for one value) of what was measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Values it was taken over.
    pub n: usize,
}

impl MeanStd {
    /// Over the finite values (`None` when there is none).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<MeanStd> {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Some(MeanStd { mean, std, n })
    }
}

/// One row of the table: a scene and a strategy over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// Scene name.
    pub scene: String,
    /// Push strategy.
    pub strategy: String,
    /// The sweep's overrides of the row (`path=value, ...`; empty in a benchmark).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub setting: String,
    /// Finished runs (seeds) in the row: the figures below are over these.
    pub runs: usize,
    /// Finished runs that ended aborted (tool lost, timeout, vision failure).
    pub aborted: usize,
    /// Runs stopped by a signal before they finished: counted here, left out of every
    /// figure (an interrupted run's `e_k` is wherever it was stopped).
    #[serde(default)]
    pub interrupted: usize,
    /// Final `e_k`.
    pub final_error: Option<MeanStd>,
    /// Iterations to termination (`k` at the end).
    pub iterations: Option<MeanStd>,
    /// Final ground-truth IoU.
    pub final_iou: Option<MeanStd>,
    /// Final heightmap RMS error, mm.
    pub final_height_rms_mm: Option<MeanStd>,
    /// Final heightmap RMS error at the shape scale, mm.
    #[serde(default)]
    pub final_shape_rms_mm: Option<MeanStd>,
    /// Plant seconds.
    pub sim_s: Option<MeanStd>,
    /// Wall seconds (set-up and loop).
    pub wall_s: Option<MeanStd>,
}

/// The table, grouped by scene then strategy in the order given.
pub fn table(rows: &[RunRow], bench: &PolicyBench) -> Vec<TableRow> {
    let mut groups: BTreeMap<(usize, usize), Vec<&RunRow>> = BTreeMap::new();
    let scene_index = |name: &str| bench.scenes.iter().position(|s| s.name == name);
    let strategy_index = |name: &str| bench.strategies.iter().position(|s| serde_name(s) == name);
    for r in rows {
        let key = (
            scene_index(&r.scene).unwrap_or(usize::MAX),
            strategy_index(&r.strategy).unwrap_or(usize::MAX),
        );
        groups.entry(key).or_default().push(r);
    }
    groups
        .into_values()
        .map(|g| summarize(&g, String::new()))
        .collect()
}

/// The termination of a run stopped by a signal (`StopRule::Interrupted`'s serde name).
pub const INTERRUPTED: &str = "interrupted";

/// One row of the table over the runs `all` (at least one; all of one scene and strategy):
/// the figures over the finished ones, the interrupted ones counted.
pub fn summarize(all: &[&RunRow], setting: String) -> TableRow {
    let g: Vec<&RunRow> = all
        .iter()
        .copied()
        .filter(|r| r.termination != INTERRUPTED)
        .collect();
    TableRow {
        scene: all.first().map(|r| r.scene.clone()).unwrap_or_default(),
        strategy: all.first().map(|r| r.strategy.clone()).unwrap_or_default(),
        setting,
        runs: g.len(),
        interrupted: all.len() - g.len(),
        aborted: g.iter().filter(|r| r.termination == "aborted").count(),
        final_error: MeanStd::of(g.iter().map(|r| r.final_error)),
        iterations: MeanStd::of(g.iter().map(|r| f64::from(r.k_end))),
        final_iou: MeanStd::of(g.iter().filter_map(|r| r.final_iou)),
        final_height_rms_mm: MeanStd::of(g.iter().filter_map(|r| r.final_height_rms_mm)),
        final_shape_rms_mm: MeanStd::of(g.iter().filter_map(|r| r.final_shape_rms_mm)),
        sim_s: MeanStd::of(g.iter().map(|r| r.sim_s)),
        wall_s: MeanStd::of(g.iter().map(|r| r.wall_s)),
    }
}

/// What a cell's run told the caller (for progress lines).
#[derive(Debug, Clone)]
pub enum CellResult {
    /// Run now, or read back from a finished folder (`resumed`).
    Done {
        /// Its figures.
        row: RunRow,
        /// Whether the folder already held the finished run.
        resumed: bool,
    },
    /// It failed before or while running (the message says how).
    Failed {
        /// The cell's folder.
        dir: PathBuf,
        /// What went wrong.
        error: String,
    },
}

impl PolicyBench {
    /// Refuses a benchmark whose cells would share a folder (two scenes of one folder name,
    /// a strategy or seed twice) or that has no cell.
    pub fn validate(&self) -> Result<()> {
        if self.scenes.is_empty() || self.strategies.is_empty() || self.seeds.is_empty() {
            bail!("a benchmark needs at least one scene, one strategy and one seed");
        }
        let mut seen = std::collections::BTreeSet::new();
        for s in &self.scenes {
            if !seen.insert(folder_name(&s.name)) {
                bail!(
                    "scene `{}` is listed twice (or two scenes share the folder name `{}`): \
                     their runs would share folders",
                    s.name,
                    folder_name(&s.name)
                );
            }
        }
        for (i, st) in self.strategies.iter().enumerate() {
            if self.strategies[..i].contains(st) {
                bail!("strategy `{}` is listed twice", serde_name(st));
            }
        }
        for (i, seed) in self.seeds.iter().enumerate() {
            if self.seeds[..i].contains(seed) {
                bail!("seed {seed} is listed twice");
            }
        }
        for (name, strategies) in &self.scene_strategies {
            if !self.scenes.iter().any(|s| &s.name == name) {
                bail!("strategies are given for scene `{name}`, which is not in the benchmark");
            }
            if strategies.is_empty() {
                bail!("scene `{name}` is given no strategy");
            }
            for (i, st) in strategies.iter().enumerate() {
                if strategies[..i].contains(st) || !self.strategies.contains(st) {
                    bail!(
                        "scene `{name}`: strategy `{}` is listed twice or is not one of the \
                         benchmark's",
                        serde_name(st)
                    );
                }
            }
        }
        Ok(())
    }

    /// Every cell, scene-major.
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for (scene, s) in self.scenes.iter().enumerate() {
            let strategies = self
                .scene_strategies
                .get(&s.name)
                .unwrap_or(&self.strategies);
            for &strategy in strategies {
                for &seed in &self.seeds {
                    cells.push(Cell {
                        scene,
                        strategy,
                        seed,
                    });
                }
            }
        }
        cells
    }

    /// The settled bed a cell's set-up starts from and how many (scene, seed) pairs of the
    /// benchmark share it; `None` for a pair whose scene cannot be described (its check then
    /// says why). Worked out for every pair at the first call.
    pub fn bed_share(&self, cell: &Cell) -> Option<BedShare> {
        self.setups
            .bed_plan
            .get_or_init(|| {
                let mut pairs: Vec<(usize, u64)> =
                    self.cells().iter().map(|c| (c.scene, c.seed)).collect();
                pairs.sort_unstable();
                pairs.dedup();
                let keys: Vec<((usize, u64), String)> = pairs
                    .into_iter()
                    .filter_map(|(scene, seed)| {
                        let mut s = self.scenes.get(scene)?.clone();
                        s.seed = seed;
                        let key = SettledBed::key_for(&s, &SimConfig::default()).ok()?;
                        Some(((scene, seed), key))
                    })
                    .collect();
                let sharing = pairs_per_bed(keys.iter().map(|(pair, key)| (*pair, key.clone())));
                keys.into_iter()
                    .map(|(pair, key)| {
                        let pairs = sharing.get(&key).copied().unwrap_or(1);
                        (pair, BedShare { key, pairs })
                    })
                    .collect()
            })
            .get(&(cell.scene, cell.seed))
            .cloned()
    }

    /// A queue handing out [`Self::cells`] (in that order) so that no worker waits on a
    /// set-up or settles a shared bed again while other work is free
    /// ([`crate::schedule`]); ask it with [`Self::setups`].
    pub fn queue(&self) -> CellQueue<(usize, u64)> {
        let cells: Vec<_> = self
            .cells()
            .iter()
            .map(|c| QueuedCell {
                pair: (c.scene, c.seed),
                bed: self.bed_share(c).filter(|b| b.pairs > 1).map(|b| b.key),
            })
            .collect();
        CellQueue::new(&cells)
    }

    /// The folder of a cell's run.
    pub fn cell_dir(&self, cell: &Cell) -> PathBuf {
        let strategy = serde_name(&cell.strategy);
        self.out
            .join(folder_name(&self.scenes[cell.scene].name))
            .join(format!("{strategy}-s{}", cell.seed))
    }

    /// Runs one cell (or reads back its finished run); `on_iteration` sees its records.
    pub fn run_cell(
        &self,
        cell: &Cell,
        stop: &StopRequest,
        on_iteration: &mut dyn FnMut(&IterationRecord),
    ) -> CellResult {
        let dir = self.cell_dir(cell);
        match self.try_cell(cell, &dir, stop, on_iteration) {
            Ok((row, resumed)) => CellResult::Done { row, resumed },
            Err(e) => CellResult::Failed {
                dir,
                error: format!("{e:#}"),
            },
        }
    }

    fn try_cell(
        &self,
        cell: &Cell,
        dir: &Path,
        stop: &StopRequest,
        on_iteration: &mut dyn FnMut(&IterationRecord),
    ) -> Result<(RunRow, bool)> {
        // Every cell takes its pair's slot, finished or not, so that the last one frees it.
        let users = self
            .cells()
            .iter()
            .filter(|c| (c.scene, c.seed) == (cell.scene, cell.seed))
            .count();
        let shared = self.setups.take(
            &(cell.scene, cell.seed),
            users,
            self.bed_share(cell).as_ref(),
        );
        let experiment = Experiment {
            scene: self.scenes[cell.scene].clone(),
            params: self.params.clone(),
            options: RunOptions {
                strategy: Some(cell.strategy),
                seed: Some(cell.seed),
                max_iterations: self.max_iterations,
                termination: self.termination,
                ..RunOptions::default()
            },
            model: self.model.clone(),
            collect: None,
            out: dir.to_path_buf(),
            cache: self.disk_cache.clone(),
        };
        let checked = experiment.check(stop)?;
        std::fs::create_dir_all(dir.parent().unwrap_or(dir))
            .with_context(|| format!("creating {}", dir.display()))?;
        sandservo_controller::shaping::claim(dir.parent().unwrap_or(dir))?;
        let folder = match prepare_output_folder(dir, ExistingOutput::Resume)? {
            OutputFolder::Finished { .. } => {
                let (summary, truth) = report::read_run(dir)?;
                checked.check_finished(&summary)?;
                return Ok((RunRow::new(&summary, truth.as_ref()), true));
            }
            OutputFolder::Ready(folder) => folder,
        };
        if stop.requested().is_some() {
            folder.abandon();
            bail!("stopped before it started");
        }
        let built = match checked.build_shared(stop, Some(&shared)) {
            Ok(built) => built,
            Err(e) => {
                folder.abandon();
                return Err(e);
            }
        };
        let outcome = built.run(folder, on_iteration)?;
        Ok((RunRow::new(&outcome.summary, Some(&outcome.truth)), false))
    }

    /// Writes `runs.csv`, `table.csv`, `table.json` and `table.html`; returns the table.
    pub fn write_tables(&self, rows: &[RunRow]) -> Result<Vec<TableRow>> {
        let table = table(rows, self);
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let mut runs = String::from(
            "scene,strategy,seed,termination,k_end,actions,first_error,final_error,final_iou,\
             final_height_rms_mm,final_shape_rms_mm,sim_s,wall_s\n",
        );
        for r in rows {
            runs.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                csv_field(&r.scene),
                r.strategy,
                r.seed,
                r.termination,
                r.k_end,
                r.actions,
                r.first_error,
                r.final_error,
                opt(r.final_iou),
                opt(r.final_height_rms_mm),
                opt(r.final_shape_rms_mm),
                r.sim_s,
                r.wall_s
            ));
        }
        self.write(&self.out.join("runs.csv"), runs.as_bytes())?;
        let links: Vec<String> = rows
            .iter()
            .map(|r| {
                let strategy = &r.strategy;
                format!(
                    "{}/{strategy}-s{}/report.html",
                    folder_name(&r.scene),
                    r.seed
                )
            })
            .collect();
        write_table_files(&self.out, &table, rows, &links, &[])?;
        Ok(table)
    }

    fn write(&self, path: &Path, bytes: &[u8]) -> Result<()> {
        write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
    }
}

/// Writes `table.csv`, `table.json` and `table.html` into `out`: the table, then the runs
/// with a link each to their report (`links[i]` for `rows[i]`, relative to `out`) and, in a
/// sweep, their overrides (`settings[i]`; empty: no such column).
pub fn write_table_files(
    out: &Path,
    table: &[TableRow],
    rows: &[RunRow],
    links: &[String],
    settings: &[String],
) -> Result<()> {
    let write = |path: &Path, bytes: &[u8]| {
        write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
    };
    let ms = |m: Option<MeanStd>| m.map_or(",".to_string(), |m| format!("{},{}", m.mean, m.std));
    let with_setting = table.iter().any(|t| !t.setting.is_empty());
    let mut csv = String::from(if with_setting {
        "scene,strategy,setting,"
    } else {
        "scene,strategy,"
    });
    csv.push_str(
        "runs,aborted,interrupted,final_error_mean,final_error_std,iterations_mean,\
         iterations_std,final_iou_mean,final_iou_std,final_height_rms_mm_mean,\
         final_height_rms_mm_std,final_shape_rms_mm_mean,final_shape_rms_mm_std,sim_s_mean,\
         sim_s_std,wall_s_mean,wall_s_std\n",
    );
    for t in table {
        let setting = if with_setting {
            format!("{},", csv_field(&t.setting))
        } else {
            String::new()
        };
        csv.push_str(&format!(
            "{},{},{setting}{},{},{},{},{},{},{},{},{},{}\n",
            csv_field(&t.scene),
            t.strategy,
            t.runs,
            t.aborted,
            t.interrupted,
            ms(t.final_error),
            ms(t.iterations),
            ms(t.final_iou),
            ms(t.final_height_rms_mm),
            ms(t.final_shape_rms_mm),
            ms(t.sim_s),
            ms(t.wall_s)
        ));
    }
    write(&out.join("table.csv"), csv.as_bytes())?;
    write(
        &out.join("table.json"),
        serde_json::to_string_pretty(&table)?.as_bytes(),
    )?;
    let mut env = report::templates()?;
    env.add_template("policy_table.html", TABLE_TEMPLATE)
        .context("the table template")?;
    let html = env
        .get_template("policy_table.html")
        .context("the table template")?
        .render(minijinja::context! {
            table => minijinja::value::Serde(&table),
            runs => minijinja::value::Serde(rows),
            dirs => minijinja::value::Serde(links),
            settings => minijinja::value::Serde(settings),
        })
        .context("rendering the table page")?;
    write(&out.join("table.html"), html.as_bytes())
}

/// The table as text for the terminal.
pub fn format_table(table: &[TableRow]) -> String {
    let ms = |m: Option<MeanStd>, digits: usize| {
        m.map_or("-".to_string(), |m| {
            format!("{:.d$} ± {:.d$}", m.mean, m.std, d = digits)
        })
    };
    // A sweep's rows differ by their setting: a column for it, as wide as the widest.
    let setting_width = table
        .iter()
        .map(|t| t.setting.chars().count())
        .max()
        .unwrap_or(0);
    let setting = |text: &str| {
        if setting_width == 0 {
            String::new()
        } else {
            format!("{text:<w$} ", w = setting_width.max(7))
        }
    };
    let mut s = format!(
        "{:<16} {:<9} {}{:>4} {:>7} {:>11} {:>17} {:>13} {:>17} {:>15} {:>15} {:>15} {:>15}\n",
        "scene",
        "strategy",
        setting("setting"),
        "runs",
        "aborted",
        "interrupted",
        "final e_k",
        "iterations",
        "final IoU",
        "height RMS mm",
        "at 10 mm, mm",
        "sim s",
        "wall s"
    );
    for t in table {
        s.push_str(&format!(
            "{:<16} {:<9} {}{:>4} {:>7} {:>11} {:>17} {:>13} {:>17} {:>15} {:>15} {:>15} {:>15}\n",
            t.scene,
            t.strategy,
            setting(&t.setting),
            t.runs,
            t.aborted,
            t.interrupted,
            ms(t.final_error, 4),
            ms(t.iterations, 1),
            ms(t.final_iou, 3),
            ms(t.final_height_rms_mm, 2),
            ms(t.final_shape_rms_mm, 2),
            ms(t.sim_s, 1),
            ms(t.wall_s, 1)
        ));
    }
    s
}

/// A CSV field, quoted when it holds a comma, a quote or a newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn share(key: &str, pairs: usize) -> BedShare {
        BedShare {
            key: key.into(),
            pairs,
        }
    }

    #[test]
    fn pairs_sharing_a_bed_get_one_slot_which_goes_with_the_last_of_them() {
        let cache: SetupCache = SetupCache::default();
        let letters = share("flat bed, seed 1", 2);
        // Two cells of the C, one of the E: the C's second cell gets the C's slot back.
        let c = cache.take(&(0, 1), 2, Some(&letters));
        let c_again = cache.take(&(0, 1), 2, Some(&letters));
        assert!(Arc::ptr_eq(&c, &c_again));
        let e = cache.take(&(1, 1), 1, Some(&letters));
        let (Some(bed_c), Some(bed_e)) = (&c.bed, &e.bed) else {
            panic!("both pairs share the bed");
        };
        assert!(Arc::ptr_eq(bed_c, bed_e), "one bed for the two letters");
        assert!(
            cache.beds.lock().expect("not poisoned").is_empty(),
            "the last pair took it: the cache holds it no longer"
        );
        // A pair whose bed no other pair shares settles its own.
        let alone = cache.take(&(2, 1), 1, Some(&share("a pile, seed 1", 1)));
        assert!(alone.bed.is_none());
        assert!(cache.take(&(3, 1), 1, None).bed.is_none());
    }

    #[test]
    fn scenes_that_differ_only_in_their_target_share_a_bed_per_seed() {
        let small = Scene::builtin("push_small").expect("built in");
        let mut other_target = small.clone();
        other_target.name = "push_small_two".into();
        if let sandservo_scenes::Target::Scripted { actions } = &mut other_target.target {
            actions.truncate(1);
        }
        let bench = PolicyBench {
            scenes: vec![
                small,
                other_target,
                Scene::builtin("tap_small").expect("built in"),
            ],
            strategies: vec![PushStrategy::Max, PushStrategy::Average],
            scene_strategies: BTreeMap::new(),
            seeds: vec![1, 2],
            params: Params::default(),
            max_iterations: None,
            termination: None,
            model: None,
            out: PathBuf::from("unused"),
            setups: SetupCache::default(),
            disk_cache: None,
        };
        let share = |scene, seed| {
            bench
                .bed_share(&Cell {
                    scene,
                    strategy: PushStrategy::Max,
                    seed,
                })
                .expect("a bed")
        };
        assert_eq!(share(0, 1), share(1, 1), "the two targets, one bed");
        assert_eq!(share(0, 1).pairs, 2);
        assert_ne!(share(0, 1).key, share(0, 2).key, "each seed its own");
        assert_eq!(share(2, 1).pairs, 1, "another bed shares with no one");
    }
}
