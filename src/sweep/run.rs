//! Running a sweep's cells: each in its own folder `OUT/cells/ID/`, locked while it runs,
//! skipped when its `result.json` is there, redone when it was interrupted.
//!
//! A cell's folder holds `cell.json` (what the cell is, how often it was started, where),
//! `run/` (the run's output folder, as `sandservo run` writes it, with its report),
//! `result.json` once it finished (the merged table's row and the sweep layer's timing) or
//! `failed.json` when it could not run. `.lock` is held (an advisory `flock`, released when
//! the process dies, however it dies) while a process works on the cell, so that two tasks
//! given overlapping work (a resubmission while the first array still runs) never run one
//! cell twice at once.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use sandservo_controller::error::ControllerError;
use sandservo_controller::plant::interrupt::StopRequest;
use sandservo_controller::shaping::{
    ExistingOutput, FolderLock, IterationRecord, OutputFolder, RunOptions, RunSummary, StopRule,
    prepare_output_folder, write_atomic,
};
use serde::{Deserialize, Serialize};
use sha2::Digest;

use super::plan::{Cell, Expansion, Plan, Setting};
use super::shard::Shard;
use crate::experiment::Experiment;
use crate::policy_bench::{BedShare, RunRow, SetupCache, pairs_per_bed};
use crate::report::{self, serde_name};
use crate::schedule::{CellQueue, QueuedCell, SetupProgress};
use crate::truth::TruthRecord;
use sandservo_sim::SimConfig;
use sandservo_sim::scenario::{self, SettledBed};

/// The resolved plan in a sweep folder.
pub const PLAN_JSON: &str = "plan.json";
/// The cells' folders.
pub const CELLS_DIR: &str = "cells";
/// What a cell is.
pub const CELL_JSON: &str = "cell.json";
/// A finished cell's figures.
pub const RESULT_JSON: &str = "result.json";
/// Why a cell could not run.
pub const FAILED_JSON: &str = "failed.json";
/// The run's output folder inside a cell's.
pub const RUN_DIR: &str = "run";
/// The Slurm tasks' logs (`sweep slurm`).
pub const LOGS_DIR: &str = "logs";
/// The sbatch array script (`sweep slurm`).
pub const SCRIPT_FILE: &str = "sweep.sbatch";
/// Held while a process works on the cell (`shaping::FolderLock`, as on every folder).
pub use sandservo_controller::shaping::LOCK_FILE;

/// `cell.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// The cell's id.
    pub id: String,
    /// Scene name.
    pub scene: String,
    /// Push strategy.
    pub strategy: String,
    /// Seed.
    pub seed: u64,
    /// The overrides.
    pub setting: Setting,
    /// How many times a run of it was started.
    pub attempts: u32,
    /// The shard that started it last (`I/N`).
    pub shard: String,
    /// The host that started it last.
    pub host: String,
}

/// `result.json`: one row of the merged table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    /// The cell's id.
    pub id: String,
    /// The overrides.
    pub setting: Setting,
    /// The run's figures (as `bench-policies` tabulates them).
    pub row: RunRow,
    /// The lowest `e_k` of the run (NaN, written `null`, when it has none).
    #[serde(deserialize_with = "crate::policy_bench::nan_if_null")]
    pub best_error: f64,
    /// Runs of the cell started, this one included.
    pub attempts: u32,
    /// The shard that ran it.
    pub shard: String,
    /// The host that ran it.
    pub host: String,
    /// When the cell's work began (lock taken), Unix seconds.
    pub started_unix_s: f64,
    /// When its result was written, Unix seconds.
    pub finished_unix_s: f64,
    /// Wall seconds of the experiment proper (controller checks, set-up, loop, report).
    pub experiment_wall_s: f64,
    /// Wall seconds of the whole cell: the experiment and the sweep layer around it (lock,
    /// records, resume checks). Their difference is the sweep layer's overhead.
    pub cell_wall_s: f64,
    /// The run had finished before (its result was lost, e.g. to a kill between the two
    /// writes) and was read back rather than redone.
    pub read_back: bool,
}

/// What became of a cell.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// It had finished before: nothing was done (`skip_s`: the wall seconds that took).
    Skipped {
        /// Its result.
        result: Box<CellResult>,
        /// Wall seconds spent finding that out.
        skip_s: f64,
    },
    /// It ran (or was read back) now.
    Done(Box<CellResult>),
    /// Another process holds it.
    Busy,
    /// A stop request (signal) ended it; it is redone next time.
    Interrupted,
    /// It could not run; `failed.json` says why; it is retried next time.
    Failed(String),
}

/// A plan expanded against its sweep folder.
#[derive(Debug)]
pub struct Sweep {
    /// The plan.
    pub plan: Plan,
    /// Its cells.
    pub expansion: Expansion,
    /// The sweep folder.
    pub out: PathBuf,
    setups: SetupCache<(String, u64)>,
    /// Which pairs of a shard share a settled bed, worked out at the first call for it.
    bed_plan: std::sync::OnceLock<ShardBeds>,
    /// The set-up and bed keys of each (variant, seed) asked for.
    keys: std::sync::Mutex<BTreeMap<(usize, u64), std::sync::Arc<CellKeys>>>,
    /// The set-up cache on disk (default: where the environment says; `None`: `--no-cache`).
    pub disk_cache: Option<std::sync::Arc<sandservo_sim::cache::DiskCache>>,
}

/// What a (variant, seed)'s set-up and settled bed are shared by: SHA-256s, hex.
#[derive(Debug)]
struct CellKeys {
    setup: String,
    bed: Option<String>,
}

/// How many of a shard's set-up pairs settle into each bed ([`SettledBed::key_for`]).
#[derive(Debug)]
struct ShardBeds {
    shard: Shard,
    pairs: BTreeMap<String, usize>,
}

/// What writing `plan.json` found in the folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlanChange {
    /// The folder had no plan.
    New,
    /// The same plan (same cells).
    Same,
    /// Another plan: how many of its cells this one keeps, and how many it had.
    Changed {
        /// Cells of the earlier plan that are also in this one (they are not redone).
        kept: usize,
        /// Cells of the earlier plan.
        earlier: usize,
    },
}

impl Sweep {
    /// Expands `plan` for the folder `out`.
    pub fn new(plan: Plan, out: &Path) -> Result<Sweep> {
        let expansion = plan.expand()?;
        Ok(Sweep {
            plan,
            expansion,
            out: out.to_path_buf(),
            setups: SetupCache::default(),
            bed_plan: std::sync::OnceLock::new(),
            keys: Default::default(),
            // No home folder (a bare batch node): no cache, the set-ups made as before.
            disk_cache: sandservo_sim::cache::DiskCache::from_env()
                .ok()
                .map(std::sync::Arc::new),
        })
    }

    /// Writes `OUT/plan.json` (atomically), saying how it relates to one already there.
    pub fn write_plan(&self) -> Result<PlanChange> {
        let path = self.out.join(PLAN_JSON);
        // A sweep's folder is one with its plan, or a new or empty one: a folder of the
        // user's is never written into (its shards write at once, so a sweep keeps no
        // single-writer lock on the whole folder; its cells are locked one by one).
        if !path.exists()
            && let Ok(entries) = std::fs::read_dir(&self.out)
        {
            let mut names: Vec<String> = entries
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                // The sweep's own names before its plan: `sweep slurm` makes `logs/` and
                // writes its script first.
                .filter(|n| {
                    n != CELLS_DIR
                        && n != LOGS_DIR
                        && n != SCRIPT_FILE
                        && !(n.starts_with("plan") && n.contains(".json"))
                })
                .collect();
            names.sort();
            if let Some(first) = names.first() {
                bail!(
                    "{} holds `{first}` and no {PLAN_JSON}: not a sweep's folder; name a new or \
                     empty one",
                    self.out.display()
                );
            }
        }
        std::fs::create_dir_all(self.out.join(CELLS_DIR))
            .with_context(|| format!("creating {}", self.out.display()))?;
        let change = if path.exists() {
            let earlier = Plan::load(&path)
                .and_then(|p| p.expand())
                .with_context(|| format!("the plan already in {}", self.out.display()))?;
            let ids: std::collections::BTreeSet<&str> =
                self.expansion.cells.iter().map(|c| c.id.as_str()).collect();
            let kept = earlier
                .cells
                .iter()
                .filter(|c| ids.contains(c.id.as_str()))
                .count();
            if kept == earlier.cells.len() && kept == ids.len() {
                PlanChange::Same
            } else {
                PlanChange::Changed {
                    kept,
                    earlier: earlier.cells.len(),
                }
            }
        } else {
            PlanChange::New
        };
        if change != PlanChange::Same {
            // Shard tasks given the TOML plan may write it at once: each through its own
            // temporary file, so that the rename is the only shared step.
            let tmp = self.out.join(format!(
                "{PLAN_JSON}.{}.{}.{}.part",
                hostname(),
                std::process::id(),
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos())
            ));
            write_atomic(&tmp, serde_json::to_string_pretty(&self.plan)?.as_bytes())
                .with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(change)
    }

    /// Writes the plan as `OUT/plan-DIGEST.json` (DIGEST: 16 hex digits of its SHA-256), once;
    /// returns its absolute path. A file of that name never changes.
    pub fn write_frozen_plan(&self) -> Result<PathBuf> {
        let bytes = serde_json::to_string_pretty(&self.plan)?;
        let digest = super::plan::hex(&sha2::Sha256::digest(bytes.as_bytes()));
        let path = std::path::absolute(self.out.join(format!(
            "plan-{}.json",
            &digest[..super::plan::ID_HEX_DIGITS]
        )))
        .with_context(|| format!("resolving {}", self.out.display()))?;
        if !path.exists() {
            write_atomic(&path, bytes.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(path)
    }

    /// A cell's folder.
    pub fn cell_dir(&self, cell: &Cell) -> PathBuf {
        self.out.join(CELLS_DIR).join(&cell.id)
    }

    /// The cells of `shard`.
    pub fn shard_cells(&self, shard: Shard) -> &[Cell] {
        &self.expansion.cells[shard.range(self.expansion.cells.len())]
    }

    /// Runs one cell of `shard` (or skips it); `users` counts the cells of `shard` that share
    /// its set-up (same [`Sweep::setup_pair`]), see [`Sweep::setup_users`].
    pub fn run_cell(
        &self,
        cell: &Cell,
        shard: Shard,
        users: usize,
        stop: &StopRequest,
        on_iteration: &mut dyn FnMut(&IterationRecord),
    ) -> Outcome {
        let bed = self.bed_share(shard, cell);
        let shared = self
            .setups
            .take(&self.setup_pair(cell), users, bed.as_ref());
        // After a stop request the remaining cells are left untouched (a Slurm task has
        // KillWait seconds before SIGKILL).
        if stop.requested().is_some() {
            return Outcome::Interrupted;
        }
        let started = Instant::now();
        let dir = self.cell_dir(cell);
        match self.try_cell(cell, shard, &dir, &shared, stop, on_iteration, started) {
            Ok(outcome) => outcome,
            Err(e) => {
                let error = format!("{e:#}");
                let record = serde_json::json!({ "id": cell.id, "error": error });
                let _ = write_atomic(
                    &dir.join(FAILED_JSON),
                    serde_json::to_string_pretty(&record)
                        .unwrap_or_default()
                        .as_bytes(),
                );
                Outcome::Failed(error)
            }
        }
    }

    /// A queue handing out the cells of `shard` (indices into [`Sweep::shard_cells`]) so that
    /// no worker waits on a set-up another is making while other work is free
    /// ([`crate::schedule`]); ask it with [`Sweep::setup_progress`].
    pub fn queue(&self, shard: Shard) -> CellQueue<(String, u64)> {
        let cells: Vec<_> = self
            .shard_cells(shard)
            .iter()
            .map(|c| QueuedCell {
                pair: self.setup_pair(c),
                bed: self
                    .bed_share(shard, c)
                    .filter(|b| b.pairs > 1)
                    .map(|b| b.key),
            })
            .collect();
        CellQueue::new(&cells)
    }

    /// Which set-ups are made, for [`Sweep::queue`].
    pub fn setup_progress(&self) -> &dyn SetupProgress<(String, u64)> {
        &self.setups
    }

    /// For each cell of `shard`, how many of the shard's cells share its set-up.
    pub fn setup_users(&self, shard: Shard) -> Vec<usize> {
        let pairs: Vec<_> = self
            .shard_cells(shard)
            .iter()
            .map(|c| self.setup_pair(c))
            .collect();
        let mut counts: BTreeMap<&(String, u64), usize> = BTreeMap::new();
        for p in &pairs {
            *counts.entry(p).or_default() += 1;
        }
        pairs.iter().map(|p| counts[p]).collect()
    }

    /// The pair whose set-up `cell` shares: the SHA-256 of what its set-up depends on
    /// ([`scenario::setup_key`] of its scene at its seed) and the seed. Cells whose scenes differ
    /// only in what the set-up does not read (`scene.protocol.*` overrides, say) share it; a
    /// scene that cannot be described keeps its digest (its check then says why).
    pub fn setup_pair(&self, cell: &Cell) -> (String, u64) {
        (self.keys(cell).setup.clone(), cell.seed)
    }

    /// The settled bed `cell`'s set-up starts from (named by the SHA-256 of its
    /// [`SettledBed::key_for`]) and how many of `shard`'s set-up pairs share it (the paper's
    /// letters at one seed share one); `None` for a scene that cannot be described.
    pub fn bed_share(&self, shard: Shard, cell: &Cell) -> Option<BedShare> {
        let key = self.keys(cell).bed.clone()?;
        let count = |beds: &ShardBeds| beds.pairs.get(&key).copied();
        let planned = self.bed_plan.get_or_init(|| self.shard_beds(shard));
        let pairs = if planned.shard == shard {
            count(planned)
        } else {
            count(&self.shard_beds(shard))
        };
        Some(BedShare {
            pairs: pairs.unwrap_or(1),
            key,
        })
    }

    fn shard_beds(&self, shard: Shard) -> ShardBeds {
        let pairs = pairs_per_bed(self.shard_cells(shard).iter().filter_map(|c| {
            let keys = self.keys(c);
            Some(((keys.setup.clone(), c.seed), keys.bed.clone()?))
        }));
        ShardBeds { shard, pairs }
    }

    /// The set-up and bed keys of `cell`'s (variant, seed), worked out once for each.
    fn keys(&self, cell: &Cell) -> std::sync::Arc<CellKeys> {
        let mut memo = self
            .keys
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let keys = memo.entry((cell.variant, cell.seed)).or_insert_with(|| {
            let variant = &self.expansion.variants[cell.variant];
            let mut scene = variant.scene.as_ref().clone();
            scene.seed = cell.seed;
            let sim = SimConfig::default();
            let sha = |k: String| super::plan::hex(&sha2::Sha256::digest(k.as_bytes()));
            std::sync::Arc::new(CellKeys {
                setup: scenario::setup_key(&scene, &sim)
                    .map(sha)
                    .unwrap_or_else(|_| variant.scene_digest.clone()),
                bed: SettledBed::key_for(&scene, &sim).ok().map(sha),
            })
        });
        std::sync::Arc::clone(keys)
    }

    #[allow(clippy::too_many_arguments)]
    fn try_cell(
        &self,
        cell: &Cell,
        shard: Shard,
        dir: &Path,
        shared: &crate::experiment::SharedSetup,
        stop: &StopRequest,
        on_iteration: &mut dyn FnMut(&IterationRecord),
        started: Instant,
    ) -> Result<Outcome> {
        let started_unix_s = unix_now();
        let result_path = dir.join(RESULT_JSON);
        // The common case of a resumed sweep: the result is there; no lock needed to read it.
        if let Some(result) = read_result(&result_path, &cell.id)? {
            return Ok(Outcome::Skipped {
                result: Box::new(result),
                skip_s: started.elapsed().as_secs_f64(),
            });
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        // The same lock as every folder's (`shaping::FolderLock`): a cell another shard is
        // running is left to it.
        let lock = match FolderLock::acquire(dir) {
            Ok(lock) => lock,
            Err(ControllerError::FolderBusy { .. }) => return Ok(Outcome::Busy),
            Err(e) => return Err(e).with_context(|| format!("locking {}", dir.display())),
        };
        // It may have finished while we waited for the lock.
        if let Some(result) = read_result(&result_path, &cell.id)? {
            return Ok(Outcome::Skipped {
                result: Box::new(result),
                skip_s: started.elapsed().as_secs_f64(),
            });
        }
        let variant = &self.expansion.variants[cell.variant];
        let cell_path = dir.join(CELL_JSON);
        let earlier_attempts = std::fs::read_to_string(&cell_path)
            .ok()
            .and_then(|t| serde_json::from_str::<CellRecord>(&t).ok())
            .map_or(0, |r| r.attempts);
        let run_dir = dir.join(RUN_DIR);
        let host = hostname();
        let experiment_started = Instant::now();
        let experiment = Experiment {
            scene: (*variant.scene).clone(),
            params: variant.params.clone(),
            options: RunOptions {
                strategy: Some(cell.strategy),
                seed: Some(cell.seed),
                max_iterations: self.plan.max_iterations,
                termination: self.plan.termination,
                ..RunOptions::default()
            },
            model: self.plan.model.clone(),
            collect: None,
            out: run_dir.clone(),
            cache: self.disk_cache.clone(),
        };
        let checked = experiment.check(stop)?;
        // A run that finished but lost its ground truth (killed between the two writes) is
        // redone: a result without IoU and height errors would stay so for good.
        let finished = match prepare_output_folder(&run_dir, ExistingOutput::Resume)? {
            OutputFolder::Finished { .. } => match report::read_run(&run_dir)? {
                (summary, Some(truth)) => Ok((summary, truth)),
                (_, None) => match prepare_output_folder(&run_dir, ExistingOutput::Overwrite)? {
                    OutputFolder::Ready(folder) => Err(folder),
                    OutputFolder::Finished { .. } => bail!("{}: not finished", run_dir.display()),
                },
            },
            OutputFolder::Ready(folder) => Err(folder),
        };
        let (summary, truth, read_back, attempts) = match finished {
            Ok((summary, truth)) => (summary, Some(truth), true, earlier_attempts.max(1)),
            Err(folder) => {
                if stop.requested().is_some() {
                    folder.abandon();
                    return Ok(Outcome::Interrupted);
                }
                let attempts = earlier_attempts + 1;
                let record = CellRecord {
                    id: cell.id.clone(),
                    scene: cell.scene.clone(),
                    strategy: serde_name(&cell.strategy),
                    seed: cell.seed,
                    setting: self.expansion.setting(cell).clone(),
                    attempts,
                    shard: shard.to_string(),
                    host: host.clone(),
                };
                write_atomic(
                    &cell_path,
                    serde_json::to_string_pretty(&record)?.as_bytes(),
                )
                .with_context(|| format!("writing {}", cell_path.display()))?;
                let built = match checked.build_shared(stop, Some(shared)) {
                    Ok(built) => built,
                    Err(e) => {
                        folder.abandon();
                        return Err(e);
                    }
                };
                let outcome = built.run(folder, on_iteration)?;
                (outcome.summary, Some(outcome.truth), false, attempts)
            }
        };
        if summary.termination.rule == StopRule::Interrupted {
            return Ok(Outcome::Interrupted);
        }
        let experiment_wall_s = experiment_started.elapsed().as_secs_f64();
        let result = self.result(
            cell,
            &summary,
            truth.as_ref(),
            ResultTiming {
                attempts,
                shard,
                host,
                started_unix_s,
                experiment_wall_s,
                read_back,
            },
            started,
        );
        write_atomic(
            &result_path,
            serde_json::to_string_pretty(&result)?.as_bytes(),
        )
        .with_context(|| format!("writing {}", result_path.display()))?;
        let _ = std::fs::remove_file(dir.join(FAILED_JSON));
        drop(lock);
        Ok(Outcome::Done(Box::new(result)))
    }

    fn result(
        &self,
        cell: &Cell,
        summary: &RunSummary,
        truth: Option<&TruthRecord>,
        t: ResultTiming,
        started: Instant,
    ) -> CellResult {
        CellResult {
            id: cell.id.clone(),
            setting: self.expansion.setting(cell).clone(),
            row: RunRow::new(summary, truth),
            best_error: summary
                .errors
                .iter()
                .copied()
                .filter(|e| e.is_finite())
                .fold(f64::NAN, f64::min),
            attempts: t.attempts,
            shard: t.shard.to_string(),
            host: t.host,
            started_unix_s: t.started_unix_s,
            finished_unix_s: unix_now(),
            experiment_wall_s: t.experiment_wall_s,
            // Taken last, so that it covers the result's own making (not its write).
            cell_wall_s: started.elapsed().as_secs_f64(),
            read_back: t.read_back,
        }
    }
}

struct ResultTiming {
    attempts: u32,
    shard: Shard,
    host: String,
    started_unix_s: f64,
    experiment_wall_s: f64,
    read_back: bool,
}

/// A cell's result, if it has one for `id` (a result of another id there is refused: the
/// folder was copied or renamed).
pub fn read_result(path: &Path, id: &str) -> Result<Option<CellResult>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let result: CellResult =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if result.id != id {
        bail!(
            "{} is the result of cell {}, not of {id}: was the folder renamed?",
            path.display(),
            result.id
        );
    }
    Ok(Some(result))
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// This machine's name (Linux: the kernel's hostname), for the records.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}
