//! One shaping experiment in the simulator, from a scene to a finished output folder: what
//! `sandservo run` does, and what the multi-run commands (`bench-policies`) repeat in
//! parallel.
//!
//! Three steps, so that callers can act between them:
//! 1. [`Experiment::check`]: the controller is built and the learned model loaded and checked
//!    (cheap: refused input costs no sand);
//! 2. [`Checked::build`]: the sand settles and the desired image `I*` is made (the set-up);
//! 3. [`Built::run`]: the closed loop, recorded into the output folder with `truth.json` and
//!    the report page.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use sandservo_controller::Params;
use sandservo_controller::dataset::collect::{CollectTarget, Collecting, collecting};
use sandservo_controller::plant::interrupt::{Interruptible, StopRequest, interruptible};
use sandservo_controller::plant::sim::{SimPlant, SimPlantConfig};
use sandservo_controller::shaping::{
    Event, FolderRecorder, IterationRecord, PreparedRun, Recorder, RunConfig, RunOptions,
    RunSummary, Shaper, write_atomic,
};
use sandservo_controller::vision::{Vision, Workspace};
use sandservo_scenes::{PushStrategy, Scene};
use sandservo_sim::SimConfig;
use sandservo_sim::cache::DiskCache;
use sandservo_sim::render::{CameraEffects, RenderConfig};
use sandservo_sim::scenario;

use crate::report::{self, ReportFiles};

/// A set-up shared by the runs of one scene and seed ([`Checked::build_shared`]), and the
/// settled bed it may share with other scenes' set-ups.
#[derive(Debug, Default)]
pub struct SharedSetup {
    /// The pair's set-up, made by its first run.
    pub setup: Mutex<Option<scenario::SceneSetup>>,
    /// The settled bed, shared with the other pairs whose scenes settle into the same world
    /// (`scenario::SettledBed::key_for`); `None` when no other pair does.
    pub bed: Option<Arc<SharedBed>>,
}

/// A settled bed shared by several (scene, seed) pairs: made by the first set-up that finds
/// the slot free; a set-up that finds it being made settles its own bed (the same one, bit for
/// bit) rather than wait, so no core idles on another's settling.
pub type SharedBed = Mutex<Option<Arc<scenario::SettledBed>>>;
use crate::truth::{TruthProbe, TruthRecord, truth_probe};

/// A scene name as a folder name: ASCII letters, digits, `-`, `_` and inner `.` kept, anything
/// else (path separators, `..`, spaces) replaced by `_`.
pub fn folder_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_matches('.').replace("..", "_");
    if s.is_empty() { "scene".into() } else { s }
}

/// What one experiment is: a scene (flags already applied and validated), the controller's
/// parameters and options, the learned model to load, and where the output goes.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The scene.
    pub scene: Scene,
    /// Controller parameters.
    pub params: Params,
    /// The protocol's overrides (strategy, seed, budget, ...).
    pub options: RunOptions,
    /// The learned strategy's network (`None`: the shipped model, loaded only when the
    /// strategy is learned).
    pub model: Option<PathBuf>,
    /// Self-learning: the dataset folder the run's own triplets are appended to.
    pub collect: Option<PathBuf>,
    /// The output folder (made ready by the caller: `shaping::prepare_output_folder`).
    pub out: PathBuf,
    /// The set-up cache on disk (`None`: every set-up made afresh, as `--no-cache`).
    pub cache: Option<Arc<DiskCache>>,
}

/// An experiment whose controller is built and checked; no sand yet.
pub struct Checked {
    experiment: Experiment,
    shaper: Shaper,
    collect: Option<CollectTarget>,
}

/// An experiment with its sand settled and `I*` made, ready to run.
pub struct Built {
    experiment: Experiment,
    shaper: Shaper,
    plant: Interruptible<Collecting<TruthProbe>>,
    desired: image::RgbImage,
    grains: usize,
    iou_initial: Option<f64>,
    setup_wall_secs: f64,
    setup_source: SetupSource,
}

/// Where a run's set-up came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupSource {
    /// Made now (the sand settled, the desired state's actions run).
    Made,
    /// Another run's of the same scene and seed in this process.
    Shared,
    /// Read from the set-up cache on disk.
    Cache,
}

/// A finished (or stopped) experiment.
#[derive(Debug)]
pub struct Outcome {
    /// The controller's record (also `summary.json`).
    pub summary: RunSummary,
    /// The ground truth (also `truth.json`).
    pub truth: TruthRecord,
    /// The report's files.
    pub report: ReportFiles,
    /// Triplets appended to the `collect` dataset.
    pub collected_triplets: usize,
}

impl Experiment {
    /// The seed the run uses: `options.seed`, else the scene's.
    pub fn seed(&self) -> u64 {
        self.options.seed.unwrap_or(self.scene.seed)
    }

    /// Builds the controller and loads the learned model (when given or needed), and checks
    /// everything that does not need the sand.
    pub fn check(mut self, stop: &StopRequest) -> Result<Checked> {
        // The run's seed is the sand's packing too, as `run --seed` makes it.
        self.scene.seed = self.seed();
        let scene = &self.scene;
        let collect = match &self.collect {
            Some(dir) => Some(CollectTarget {
                vision: Vision::new(
                    self.params.clone(),
                    Workspace::polygon(scene.workspace_px.clone()).context("workspace")?,
                )
                .context("--collect")?,
                dataset: dir.clone(),
                label_below_m: 0.5 * (scene.robot.push_height_m + scene.robot.travel_height_m),
            }),
            None => None,
        };
        let mut shaper = Shaper::from_scene(scene, self.params.clone(), &self.options)
            .with_context(|| format!("controller for scene `{}`", scene.name))?
            .with_stop_request(stop.clone());
        if self.model.is_some() || shaper.config().strategy == PushStrategy::Learned {
            let model = crate::models::push_model(self.model.as_deref()).with_context(|| {
                match &self.model {
                    Some(m) => format!("--model {}", m.display()),
                    None => format!("the default model {}", crate::models::DEFAULT_MODEL_PATH),
                }
            })?;
            if model.contour_samples() != self.params.contour.samples {
                bail!(
                    "the model takes contours of N = {} samples, the params' contour.samples is {}",
                    model.contour_samples(),
                    self.params.contour.samples
                );
            }
            let sha256 = crate::models::model_sha256(self.model.as_deref())
                .context("hashing the push model")?;
            shaper = shaper
                .with_push_model(Box::new(model))
                .with_push_model_sha256(sha256);
        }
        shaper
            .check_ready()
            .with_context(|| format!("controller for scene `{}`", scene.name))?;
        Ok(Checked {
            experiment: self,
            shaper,
            collect,
        })
    }
}

impl Checked {
    /// The experiment.
    pub fn experiment(&self) -> &Experiment {
        &self.experiment
    }

    /// Whether `finished` (a summary read back from the output folder) is this run: the same
    /// configuration (scene, seed, strategy, selection, termination and budget, and for a
    /// learned-strategy run the same model) and the same controller parameters. A resumed
    /// benchmark or `run --resume` reads a finished run back only then; otherwise the error
    /// names the folder and what differs, so that runs of another set-up are never mixed in.
    pub fn check_finished(&self, finished: &RunSummary) -> Result<()> {
        let want = self.config();
        let mut have = finished.config.clone();
        let mut want_cmp = want.clone();
        // The model drives only learned pushes: a maximum or average run is the same run
        // whichever model was loaded beside it.
        if want.strategy != PushStrategy::Learned {
            have.push_model_sha256 = None;
            want_cmp.push_model_sha256 = None;
        }
        let mut differences = differing_fields(&have, &want_cmp)?;
        // The controller's parameters as the run uses them (the scene's robot applied).
        let params = self.shaper.params();
        if finished.params != *params {
            differences.extend(
                differing_fields(&finished.params, params)?
                    .into_iter()
                    .map(|d| format!("params.{d}")),
            );
        }
        if !differences.is_empty() {
            bail!(
                "{} holds a finished run of another set-up ({}): remove it, or choose another \
                 output folder",
                self.experiment.out.display(),
                differences.join("; ")
            );
        }
        Ok(())
    }

    /// Runs the loop on the real arm of `arm` toward `desired` into the output folder:
    /// `summary.json`, `events.jsonl`, the images and the report (no ground truth: there is
    /// none on the arm). The arm is stopped when the run ends, however it ends.
    #[cfg(feature = "kinova")]
    pub fn run_on_arm(
        mut self,
        arm: sandservo_controller::plant::arm_config::ArmConfig,
        desired: &image::RgbImage,
        stop: &StopRequest,
        mut folder: PreparedRun,
        on_iteration: &mut dyn FnMut(&IterationRecord),
    ) -> Result<RunSummary> {
        use sandservo_controller::plant::kinova::KinovaPlant;
        let out = folder.dir().to_path_buf();
        let plant = KinovaPlant::connect(arm).context("connecting to the arm")?;
        folder.clear().context("output folder")?;
        let mut plant = interruptible(plant, stop.clone());
        let mut recorder = Observed::create(&out, on_iteration)?;
        let summary = self
            .shaper
            .run(&mut plant, desired, &mut recorder)
            .context("shaping run on the arm")?;
        report::write_run_report(&out, &summary, None)
            .with_context(|| format!("writing the report in {}", out.display()))?;
        folder.finish().context("output folder")?;
        Ok(summary)
    }

    /// The run's configuration (strategy, termination, ...).
    pub fn config(&self) -> &RunConfig {
        self.shaper.config()
    }

    /// Settles the sand and makes `I*` (the set-up; tens of seconds on a full-size scene).
    pub fn build(self, stop: &StopRequest) -> Result<Built> {
        self.build_shared(stop, None)
    }

    /// [`build`](Self::build), sharing the set-up through `shared` with the other runs of
    /// the same scene and seed: the first one makes it (the others wait for it), the others
    /// start from it (the same world, bit for bit: `scenario::prepare_from`).
    pub fn build_shared(self, stop: &StopRequest, shared: Option<&SharedSetup>) -> Result<Built> {
        let t0 = Instant::now();
        let scene = &self.experiment.scene;
        let render = RenderConfig {
            effects: CameraEffects::realsense(self.experiment.seed()),
            ..RenderConfig::default()
        };
        let sim = SimConfig::default();
        let cache = self.experiment.cache.as_deref();
        let key = cache
            .map(|_| DiskCache::key(scene, &sim, &render))
            .transpose()
            .context("the set-up cache's key")?;
        let cached = || cache.zip(key.as_deref()).and_then(|(c, k)| c.get(k));
        // A set-up made now goes into the cache for the next run (a cache that cannot be
        // written is said, not fatal: the run has its set-up).
        let store = |setup: &scenario::SceneSetup| {
            if let (Some(c), Some(k)) = (cache, key.as_deref())
                && let Err(e) = c.put(k, setup)
            {
                eprintln!("warning: {e}");
            }
        };
        let mut source = SetupSource::Made;
        let prepared = match shared {
            None => match cached() {
                Some(s) => {
                    source = SetupSource::Cache;
                    scenario::prepare_from(scene, sim, render, &s)
                }
                None => scenario::prepare_with_setup(scene, sim, render).map(|(p, s)| {
                    store(&s);
                    p
                }),
            },
            Some(shared) => {
                let mut setup = shared
                    .setup
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                if setup.is_none()
                    && let Some(s) = cached()
                {
                    source = SetupSource::Cache;
                    *setup = Some(s);
                } else if setup.is_some() {
                    source = SetupSource::Shared;
                }
                match setup.as_ref() {
                    Some(s) => scenario::prepare_from(scene, sim, render, s),
                    None => match shared_bed(shared.bed.as_deref(), scene, sim.clone()) {
                        Ok(Some(bed)) => scenario::prepare_on_bed(scene, sim, render, &bed),
                        Ok(None) => scenario::prepare_with_setup(scene, sim, render),
                        Err(e) => Err(e),
                    }
                    .map(|(p, s)| {
                        store(&s);
                        *setup = Some(s);
                        p
                    }),
                }
            }
        }
        .with_context(|| format!("preparing scene `{}`", scene.name))?;
        let desired_truth = prepared.desired_heightmap.clone();
        let grains = prepared.world.grain_count();
        let (plant, desired) = SimPlant::from_scenario(prepared, scene, SimPlantConfig::default())
            .context("simulated plant")?;
        let plant = interruptible(
            collecting(truth_probe(plant, desired_truth), self.collect),
            stop.clone(),
        );
        let probe = plant.inner().inner();
        let iou_initial = probe.hooks().iou_now(probe.inner());
        Ok(Built {
            experiment: self.experiment,
            shaper: self.shaper,
            plant,
            desired,
            grains,
            iou_initial,
            setup_wall_secs: t0.elapsed().as_secs_f64(),
            setup_source: source,
        })
    }
}

/// The settled bed for `scene` from `slot`: the one there, or one settled now and left there
/// for the other pairs; `None` (settle alone) when there is no slot or another set-up is
/// settling it right now.
fn shared_bed(
    slot: Option<&SharedBed>,
    scene: &Scene,
    sim: SimConfig,
) -> Result<Option<Arc<scenario::SettledBed>>, sandservo_sim::SimError> {
    let Some(slot) = slot else {
        return Ok(None);
    };
    let mut bed = match slot.try_lock() {
        Ok(bed) => bed,
        Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
        Err(std::sync::TryLockError::WouldBlock) => return Ok(None),
    };
    if let Some(b) = bed.as_ref() {
        // A bed settled for another key (the benchmark's plan and the checked scene
        // disagree) is not used: this set-up settles its own.
        let mine = scenario::SettledBed::key_for(scene, &sim)?;
        return Ok((b.key() == mine).then(|| Arc::clone(b)));
    }
    let made = Arc::new(scenario::SettledBed::settle(scene, sim)?);
    *bed = Some(Arc::clone(&made));
    Ok(Some(made))
}

/// Forwards to the folder recorder and tells the caller of each iteration.
struct Observed<'a> {
    inner: FolderRecorder,
    on_iteration: &'a mut dyn FnMut(&IterationRecord),
}

impl<'a> Observed<'a> {
    fn create(
        out: &std::path::Path,
        on_iteration: &'a mut dyn FnMut(&IterationRecord),
    ) -> Result<Self> {
        Ok(Self {
            inner: FolderRecorder::create(out)
                .with_context(|| format!("output folder {}", out.display()))?,
            on_iteration,
        })
    }
}

impl Recorder for Observed<'_> {
    fn start(
        &mut self,
        config: &RunConfig,
        desired: &image::RgbImage,
    ) -> sandservo_controller::error::Result<()> {
        self.inner.start(config, desired)
    }
    fn event(&mut self, event: &Event) -> sandservo_controller::error::Result<()> {
        self.inner.event(event)
    }
    fn iteration(
        &mut self,
        record: &IterationRecord,
        image: &image::RgbImage,
    ) -> sandservo_controller::error::Result<()> {
        (self.on_iteration)(record);
        self.inner.iteration(record, image)
    }
    fn finish(&mut self, summary: &RunSummary) -> sandservo_controller::error::Result<()> {
        self.inner.finish(summary)
    }
}

impl Built {
    /// Grains in the world.
    pub fn grains(&self) -> usize {
        self.grains
    }

    /// Where the set-up came from (made, shared, the cache).
    pub fn setup_source(&self) -> SetupSource {
        self.setup_source
    }

    /// Wall seconds of the set-up.
    pub fn setup_wall_secs(&self) -> f64 {
        self.setup_wall_secs
    }

    /// The iteration budget `K` (for progress bars: `K + 1` observations at most).
    pub fn max_iterations(&self) -> u32 {
        self.shaper.config().termination.max_iterations
    }

    /// Runs the loop into the output folder; `on_iteration` sees every record as it is made.
    /// Writes `summary.json`, `events.jsonl`, the images, `truth.json` and the report, also
    /// for a run that was interrupted or aborted (see `summary.termination`). `folder` (the
    /// experiment's, from `shaping::prepare_output_folder`) loses its earlier run now, and
    /// gets its completion marker after the report.
    pub fn run(
        mut self,
        mut folder: PreparedRun,
        on_iteration: &mut dyn FnMut(&IterationRecord),
    ) -> Result<Outcome> {
        let out = folder.dir().to_path_buf();
        if out != self.experiment.out {
            bail!(
                "the folder prepared ({}) is not the experiment's ({})",
                out.display(),
                self.experiment.out.display()
            );
        }
        folder.clear().context("output folder")?;
        let mut recorder = Observed::create(&out, on_iteration)?;
        let summary = self
            .shaper
            .run(&mut self.plant, &self.desired, &mut recorder)
            .context("shaping run")?;
        let (collecting, _) = self.plant.into_parts();
        let (probe, collector) = collecting.into_parts();
        let collected_triplets = collector.triplets();
        let (plant, log) = probe.into_parts();
        let times = plant.times();
        let truth = TruthRecord {
            iou_initial: self.iou_initial,
            iou_final: log.iou_now(&plant),
            iou_per_iteration: log.iou_per_observation().to_vec(),
            height_rms_mm_per_iteration: log.height_rms_mm_per_observation().to_vec(),
            shape_rms_mm_per_iteration: log.shape_rms_mm_per_observation().to_vec(),
            grains: self.grains,
            grains_lost: plant.world().grains_accounting().lost,
            physics_wall_secs: times.physics.as_secs_f64(),
            render_wall_secs: times.render.as_secs_f64(),
            frames_rendered: times.frames,
            frames_with_sand_rendered: times.sand_frames,
            setup_wall_secs: self.setup_wall_secs,
        };
        let truth_path = out.join("truth.json");
        write_atomic(
            &truth_path,
            serde_json::to_string_pretty(&truth)?.as_bytes(),
        )
        .with_context(|| format!("writing {}", truth_path.display()))?;
        let report = report::write_run_report(&out, &summary, Some(&truth))
            .with_context(|| format!("writing the report in {}", out.display()))?;
        folder.finish().context("output folder")?;
        Ok(Outcome {
            summary,
            truth,
            report,
            collected_triplets,
        })
    }
}

/// The fields in which `have` (the finished run's) and `want` (the asked run's) differ, each
/// as `path: HAVE recorded, WANT asked`, compared on their JSON form (nested objects field by
/// field).
fn differing_fields<T: serde::Serialize>(have: &T, want: &T) -> Result<Vec<String>> {
    fn walk(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                let null = serde_json::Value::Null;
                for k in keys {
                    let sub = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(
                        &sub,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push(format!("{path}: {a} recorded, {b} asked")),
            _ => {}
        }
    }
    let a = serde_json::to_value(have).context("comparing runs")?;
    let b = serde_json::to_value(want).context("comparing runs")?;
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    Ok(out)
}
