//! What a run records: one [`IterationRecord`] per observation, [`Event`]s as they happen,
//! and the [`RunSummary`]; and the [`Recorder`]s that keep them (a folder, memory, nothing).
//!
//! A [`FolderRecorder`] writes:
//! - `desired.png`: `I*`;
//! - `iter_001.png`, `iter_002.png`, ...: `I_k`, the image each `e_k` was computed on;
//! - `events.jsonl`: one JSON object per event (`"event"` names it; `wall_s`, `sim_s`),
//!   written and flushed line by line as things happen (a crash loses at most the line being
//!   written);
//! - `summary.json`: the [`RunSummary`] (`scene`, `strategy`, `select`, `seed`, `errors`
//!   `e_1..e_K`, `actions`, `termination`, `rules_fired`, `wall_secs`, `sim_secs`,
//!   `iterations` with ROIs, contours and timings, `config`, `params`), written whole or not
//!   at all ([`crate::shaping::write_atomic`]).
//!
//! The folder should be made ready first ([`crate::shaping::prepare_output_folder`]): the
//! recorder itself overwrites what it writes.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::params::Params;
use crate::policy::{Action, FarthestPair, Orientation, Selected};
use crate::servo::{ExecutionReport, LegReport};
use crate::shaping::RunConfig;
use crate::shaping::termination::{RuleFiring, StopRule};
use crate::vision::{PushFeatures, TapTarget};
use sandservo_scenes::{PushStrategy, Selection};

/// An action as logged: what was executed, and what was asked before workspace clipping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionRecord {
    /// The iteration.
    pub k: u32,
    /// The executed action (`"type": "push"` with `start_px`, `end_px`, `theta_rad`, or
    /// `"type": "tap"` with `at_px`).
    #[serde(flatten)]
    pub action: Action,
    /// The push strategy, for a push.
    pub strategy: Option<PushStrategy>,
    /// Whether clipping into the workspace moved a pixel.
    pub clipped: bool,
    /// The action before clipping, when clipping moved it.
    pub requested: Option<Action>,
    /// The approach waypoint `B` of a push, px.
    pub approach_px: Option<[f64; 2]>,
}

/// The push features and the strategy's intermediate results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushRecord {
    /// ROI, clipped ROI, `x^P_k` and the near contour.
    pub features: PushFeatures,
    /// The farthest pair (maximum strategy).
    pub farthest: Option<FarthestPair>,
    /// Clipped-ROI draws used.
    pub draws: u32,
}

/// Wall-clock seconds spent in each phase of an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WallTimes {
    /// Settling, waiting for the frame, vision of `I_k` and `e_k`, s.
    pub observe_s: f64,
    /// Selection and the policy, s.
    pub decide_s: f64,
    /// Planning and executing the action, s.
    pub execute_s: f64,
    /// Of the three, the vision pipeline: features and `e_k` of `I_k`, the policy, and tool
    /// detection in every servo frame, s.
    #[serde(default)]
    pub vision_s: f64,
    /// Of the three, the plant stepping physics (a simulated plant; `None` on hardware), s.
    #[serde(default)]
    pub physics_s: Option<f64>,
    /// Of the three, the plant rendering camera frames (a simulated plant), s.
    #[serde(default)]
    pub render_s: Option<f64>,
    /// Camera frames rendered in the iteration, and how many redrew moved sand.
    #[serde(default)]
    pub frames: Option<[u64; 2]>,
}

impl WallTimes {
    /// Observe + decide + execute, s.
    pub fn total_s(&self) -> f64 {
        self.observe_s + self.decide_s + self.execute_s
    }
}

/// One iteration: the observation `I_k`, `e_k`, and the action taken (if any).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// `k`, 1-based.
    pub k: u32,
    /// `e_k`.
    pub error: f64,
    /// Plant time when `I_k` was captured, s.
    pub observed_s: f64,
    /// Tool centroid detected in `I_k`, px (it should be at `H`).
    pub tool_px: Option<[f64; 2]>,
    /// The selector's decision.
    pub selected: Option<Selected>,
    /// The action made.
    pub action: Option<ActionRecord>,
    /// Push features, for a push.
    pub push: Option<PushRecord>,
    /// The tap cell, for a tap.
    pub tap: Option<TapTarget>,
    /// The execution of the action.
    pub execution: Option<ExecutionReport>,
    /// Why there was no action, or what failed.
    pub note: Option<String>,
    /// Wall-clock split.
    pub wall: WallTimes,
    /// Plant time at the start of the iteration, s.
    pub sim_start_s: f64,
    /// Plant time at its end, s.
    pub sim_end_s: f64,
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Termination {
    /// Why.
    pub rule: StopRule,
    /// At which iteration.
    pub k: u32,
    /// In words.
    pub detail: String,
}

/// Everything about a finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scene name.
    pub scene: String,
    /// Push strategy of the protocol (in an interactive run the operator picks one per push:
    /// see `actions[].strategy`).
    pub strategy: PushStrategy,
    /// Action-type selection.
    pub select: Selection,
    /// Seed of the controller's random draws.
    pub seed: u64,
    /// `α` of the automatic selection.
    pub alpha: f64,
    /// Tool orientation option.
    pub orientation: Orientation,
    /// `e_1, ..., e_K` (`e_1` from the initial image).
    pub errors: Vec<f64>,
    /// One object per action, in order.
    pub actions: Vec<ActionRecord>,
    /// How the run ended.
    pub termination: Termination,
    /// Every firing of the strict, relaxed and target rules.
    pub rules_fired: Vec<RuleFiring>,
    /// Wall-clock seconds of the whole run.
    pub wall_secs: f64,
    /// Plant seconds of the whole run.
    pub sim_secs: f64,
    /// The iterations.
    pub iterations: Vec<IterationRecord>,
    /// The run's configuration.
    pub config: RunConfig,
    /// The controller parameters used.
    pub params: Params,
}

/// Medians over the iterations that executed an action (issue 6's benchmark figure: wall
/// time per iteration, observe + decide + execute, and its split), s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IterationWallSplit {
    /// Iterations with an action.
    pub iterations: usize,
    /// Median of observe + decide + execute.
    pub total_s: f64,
    /// Median physics (simulated plants only).
    pub physics_s: Option<f64>,
    /// Median rendering (simulated plants only).
    pub render_s: Option<f64>,
    /// Median vision (features, `e_k`, policy, tool detection).
    pub vision_s: f64,
    /// Median of the rest (recording, servo logic, settling bookkeeping): total minus the
    /// three, per iteration.
    pub other_s: f64,
}

impl std::fmt::Display for IterationWallSplit {
    /// `2.10 s = physics 1.51 s + rendering 0.44 s + vision 0.149 s + other 0.002 s` (`-` for
    /// what the plant does not report).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} s"));
        write!(
            f,
            "{:.2} s = physics {} + rendering {} + vision {:.3} s + other {:.3} s",
            self.total_s,
            opt(self.physics_s),
            opt(self.render_s),
            self.vision_s,
            self.other_s
        )
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

impl RunSummary {
    /// Per-iteration wall-time medians over the iterations that executed an action; `None`
    /// when none did.
    pub fn wall_split(&self) -> Option<IterationWallSplit> {
        let acted: Vec<&WallTimes> = self
            .iterations
            .iter()
            .filter(|it| it.execution.is_some())
            .map(|it| &it.wall)
            .collect();
        let total_s = median(acted.iter().map(|w| w.total_s()).collect())?;
        let opt = |f: fn(&WallTimes) -> Option<f64>| {
            let v: Option<Vec<f64>> = acted.iter().map(|w| f(w)).collect();
            v.and_then(median)
        };
        Some(IterationWallSplit {
            iterations: acted.len(),
            total_s,
            physics_s: opt(|w| w.physics_s),
            render_s: opt(|w| w.render_s),
            vision_s: median(acted.iter().map(|w| w.vision_s).collect()).unwrap_or(0.0),
            other_s: median(
                acted
                    .iter()
                    .map(|w| {
                        w.total_s()
                            - w.vision_s
                            - w.physics_s.unwrap_or(0.0)
                            - w.render_s.unwrap_or(0.0)
                    })
                    .collect(),
            )
            .unwrap_or(0.0),
        })
    }
}

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EventKind {
    /// The run started.
    Started {
        /// Scene name.
        scene: String,
        /// Seed.
        seed: u64,
    },
    /// The tool was brought to `H`.
    Homed,
    /// `I_k` was observed.
    Observed {
        /// `k`.
        k: u32,
        /// `e_k`.
        error: f64,
        /// Tool centroid in `I_k`, px.
        tool_px: Option<[f64; 2]>,
    },
    /// A termination rule fired.
    RuleFired {
        /// The firing.
        firing: RuleFiring,
    },
    /// The action type was selected.
    Selected {
        /// `k`.
        k: u32,
        /// The choice (with the automatic rule's terms).
        selected: Selected,
    },
    /// The action was decided.
    Decided {
        /// The action.
        action: ActionRecord,
    },
    /// One leg of the action was done.
    Leg {
        /// `k`.
        k: u32,
        /// The leg.
        leg: LegReport,
    },
    /// The action was executed.
    Executed {
        /// `k`.
        k: u32,
        /// Plant seconds it took.
        duration_s: f64,
    },
    /// The policy found nothing to do.
    NothingToDo {
        /// `k`.
        k: u32,
        /// Why.
        reason: String,
    },
    /// A failure stopped the run; the arm was stopped.
    Aborted {
        /// `k`.
        k: u32,
        /// Why.
        reason: String,
    },
    /// The run ended.
    Finished {
        /// How.
        termination: Termination,
    },
}

/// An event with its times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Wall-clock seconds since the run started.
    pub wall_s: f64,
    /// Plant time, s.
    pub sim_s: f64,
    /// What happened.
    #[serde(flatten)]
    pub kind: EventKind,
}

/// Keeps a run's records.
pub trait Recorder {
    /// The run starts: its configuration and `I*`.
    fn start(&mut self, config: &RunConfig, desired: &RgbImage) -> Result<()>;
    /// Something happened.
    fn event(&mut self, event: &Event) -> Result<()>;
    /// Iteration `record.k` is done; `image` is its `I_k`.
    fn iteration(&mut self, record: &IterationRecord, image: &RgbImage) -> Result<()>;
    /// The run is over.
    fn finish(&mut self, summary: &RunSummary) -> Result<()>;
}

/// Records nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NullRecorder;

impl Recorder for NullRecorder {
    fn start(&mut self, _: &RunConfig, _: &RgbImage) -> Result<()> {
        Ok(())
    }
    fn event(&mut self, _: &Event) -> Result<()> {
        Ok(())
    }
    fn iteration(&mut self, _: &IterationRecord, _: &RgbImage) -> Result<()> {
        Ok(())
    }
    fn finish(&mut self, _: &RunSummary) -> Result<()> {
        Ok(())
    }
}

/// Keeps everything in memory (tests, the suite runner).
#[derive(Debug, Clone, Default)]
pub struct MemoryRecorder {
    /// The events.
    pub events: Vec<Event>,
    /// The iterations.
    pub iterations: Vec<IterationRecord>,
    /// `I_k` of each iteration, when `keep_images`.
    pub images: Vec<RgbImage>,
    /// Whether to keep the images.
    pub keep_images: bool,
    /// The summary, once finished.
    pub summary: Option<RunSummary>,
}

impl Recorder for MemoryRecorder {
    fn start(&mut self, _: &RunConfig, _: &RgbImage) -> Result<()> {
        Ok(())
    }
    fn event(&mut self, event: &Event) -> Result<()> {
        self.events.push(event.clone());
        Ok(())
    }
    fn iteration(&mut self, record: &IterationRecord, image: &RgbImage) -> Result<()> {
        self.iterations.push(record.clone());
        if self.keep_images {
            self.images.push(image.clone());
        }
        Ok(())
    }
    fn finish(&mut self, summary: &RunSummary) -> Result<()> {
        self.summary = Some(summary.clone());
        Ok(())
    }
}

/// Writes a run's output folder (module doc).
#[derive(Debug)]
pub struct FolderRecorder {
    dir: PathBuf,
    events: Option<BufWriter<File>>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ControllerError {
    ControllerError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

impl FolderRecorder {
    /// Creates the folder (and its parents) if needed. Files of an earlier run there are
    /// overwritten: use [`crate::shaping::prepare_output_folder`] first so that two runs never
    /// mix.
    pub fn create(dir: impl Into<PathBuf>) -> Result<Self> {
        let dir = dir.into();
        fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        Ok(Self { dir, events: None })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `iter_XXX.png` of iteration `k`.
    pub fn image_path(&self, k: u32) -> PathBuf {
        self.dir.join(format!("iter_{k:03}.png"))
    }

    fn save_png(&self, path: &Path, image: &RgbImage) -> Result<()> {
        crate::shaping::claim(path)?;
        image.save(path).map_err(|e| io_err(path, e))
    }
}

impl Recorder for FolderRecorder {
    fn start(&mut self, _: &RunConfig, desired: &RgbImage) -> Result<()> {
        self.save_png(&self.dir.join("desired.png"), desired)?;
        let path = self.dir.join("events.jsonl");
        crate::shaping::claim(&path)?;
        let file = File::create(&path).map_err(|e| io_err(&path, e))?;
        self.events = Some(BufWriter::new(file));
        Ok(())
    }

    fn event(&mut self, event: &Event) -> Result<()> {
        let path = self.dir.join("events.jsonl");
        let Some(w) = self.events.as_mut() else {
            return Err(io_err(&path, "event before start"));
        };
        // One complete line per event, flushed at once: the file is readable while the run
        // goes on, and a crash tears at most the line being written.
        let mut line = serde_json::to_vec(event).map_err(|e| io_err(&path, e))?;
        line.push(b'\n');
        w.write_all(&line).map_err(|e| io_err(&path, e))?;
        w.flush().map_err(|e| io_err(&path, e))
    }

    fn iteration(&mut self, record: &IterationRecord, image: &RgbImage) -> Result<()> {
        self.save_png(&self.image_path(record.k), image)
    }

    fn finish(&mut self, summary: &RunSummary) -> Result<()> {
        if let Some(mut w) = self.events.take() {
            let path = self.dir.join("events.jsonl");
            w.flush().map_err(|e| io_err(&path, e))?;
        }
        let path = self.dir.join("summary.json");
        let text = serde_json::to_string_pretty(summary).map_err(|e| io_err(&path, e))?;
        crate::shaping::write_atomic(&path, (text + "\n").as_bytes())
    }
}
