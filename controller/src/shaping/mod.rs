//! The loop of one shaping experiment (paper Sect. 5-8): observe `I_k` with the tool at `H`,
//! compute `e_k`, check the termination rules, select and decide an action, execute it by
//! visual servoing, log, repeat. The same loop runs on the simulator and on the arm: it sees
//! the world only through a [`Plant`].
//!
//! ```text
//! Shaper::from_scene(&scene, params, &options)?      // policy, selector, executor, vision
//!     .with_push_model(model)                        // optional: the learned strategy
//!     .run(&mut plant, &desired_image, &mut recorder)? -> RunSummary
//! ```
//!
//! Iteration `k` (1-based): stop the arm and let the sand come to rest ([`settle_or_pause`]:
//! the simulation settles, the arm pauses), wait for a frame captured after
//! settling (`I_k`), `e_k = 1 - NMI(I_k, I*)`; the [`TerminationMonitor`] may stop the run
//! here (before acting at `k`); otherwise the selector picks push (with a strategy) or tap,
//! the policy computes the action (clipped into the workspace), the executor runs its plan.
//! `max_iterations = K` actions give `K + 1` errors. Before `I_1` the tool is servoed to `H`.
//!
//! Failures (tool lost, camera stopped, a leg timing out, a vision or plant error) stop the
//! arm and end the run with [`StopRule::Aborted`] and the reason; the summary is still written
//! and returned. Only a failing recorder, an unusable `I*` or bad parameters make
//! [`Shaper::run`] return an error.
//!
//! Determinism: every random draw (clipped ROI, tie-breaks) comes from one [`SeededRng`]
//! seeded with the run's seed, consumed in a fixed order; given a deterministic plant, the same
//! seed gives the same actions and the same `e_k`. Wall times are recorded but never decide.

use std::sync::Arc;
use std::time::Instant;

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::params::Params;
use crate::plant::interrupt::StopRequest;
use crate::plant::{CameraFrame, Plant, PlantWallTimes, settle_or_pause, wall_times};
use crate::policy::{
    ActionSelector, AutoSelector, Choice, InteractiveSelector, Operator, Orientation, PushModel,
    PushOutcome, PushPolicy, ScheduleSelector, SelectionContext, TapMemory, TapOutcome,
    TerminalOperator, decide_tap,
};
use crate::servo::{Executor, LegName, ServoError, home_plan, plan_action};
use crate::vision::{Frame, Vision, Workspace};
use crate::{SeededRng, seeded_rng};
use sandservo_scenes::{ActionKind, Protocol, PushStrategy, Scene, Selection, TerminationRule};

pub use folder::{
    ExistingOutput, FINISHED_FILE, FolderLock, LOCK_FILE, MANIFEST_FILE, OutputFolder, PreparedRun,
    RUN_FOLDER, claim, finished_run, open_command_folder, owned_entries, prepare_output_folder,
    read_manifest, write_atomic,
};
pub use record::{
    ActionRecord, Event, EventKind, FolderRecorder, IterationRecord, IterationWallSplit,
    MemoryRecorder, NullRecorder, PushRecord, Recorder, RunSummary, Termination, WallTimes,
};
pub use termination::{RuleFiring, StopRule, TerminationConfig, TerminationMonitor};

mod folder;
mod record;
mod termination;

/// Overrides of a scene's protocol (the CLI's flags). `None` keeps the scene's value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOptions {
    /// `--strategy`.
    pub strategy: Option<PushStrategy>,
    /// `--select`.
    pub select: Option<Selection>,
    /// `--alpha`.
    pub alpha: Option<f64>,
    /// `--orientation` (otherwise `params.policy.orientation`).
    pub orientation: Option<Orientation>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--max-iters`.
    pub max_iterations: Option<u32>,
    /// The termination rule.
    pub termination: Option<TerminationRule>,
    /// `ē`.
    pub target_error: Option<f64>,
    /// Keep going after the termination rule fires (the paper's dashed curves).
    pub keep_going: bool,
}

/// The configuration of one run (scene protocol with the overrides applied).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Scene name.
    pub scene: String,
    /// Seed of the controller's random draws.
    pub seed: u64,
    /// Push strategy for scheduled and automatic pushes.
    pub strategy: PushStrategy,
    /// Action-type selection.
    pub select: Selection,
    /// The schedule (for [`Selection::Schedule`]).
    pub schedule: Vec<ActionKind>,
    /// `α` of the automatic selection.
    pub alpha: f64,
    /// Tool orientation option.
    pub orientation: Orientation,
    /// Termination.
    pub termination: TerminationConfig,
    /// Which push model was attached ([`Shaper::with_push_model_sha256`]; the CLI records
    /// the SHA-256 of the model's two files), so that a run folder says which network its
    /// learned pushes came from. `None`: no model (or a summary written before this field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub push_model_sha256: Option<String>,
}

impl RunConfig {
    /// A scene's protocol with `options` applied; the relaxed increase and the orientation
    /// default come from `params`.
    pub fn from_scene(scene: &Scene, params: &Params, options: &RunOptions) -> Self {
        let p = &scene.protocol;
        RunConfig {
            scene: scene.name.clone(),
            seed: options.seed.unwrap_or(scene.seed),
            strategy: options.strategy.unwrap_or(p.strategy),
            select: options.select.unwrap_or(p.select),
            schedule: p.schedule.clone(),
            alpha: options.alpha.unwrap_or(p.alpha),
            orientation: options.orientation.unwrap_or(params.policy.orientation),
            termination: TerminationConfig {
                rule: options.termination.unwrap_or(p.termination),
                relaxed_max_increase: params.termination.relaxed_max_increase,
                target_error: options.target_error.unwrap_or(p.target_error),
                max_iterations: options.max_iterations.unwrap_or(p.max_iterations),
                keep_going: options.keep_going,
            },
            push_model_sha256: None,
        }
    }

    /// The protocol this configuration describes.
    pub fn protocol(&self) -> Protocol {
        Protocol {
            strategy: self.strategy,
            select: self.select,
            schedule: self.schedule.clone(),
            alpha: self.alpha,
            termination: self.termination.rule,
            target_error: self.termination.target_error,
            max_iterations: self.termination.max_iterations,
        }
    }
}

/// One experiment's controller: vision, policies, selector, executor (module doc).
pub struct Shaper {
    config: RunConfig,
    params: Params,
    vision: Vision,
    executor: Executor,
    push: PushPolicy,
    selector: Box<dyn ActionSelector>,
    /// A request from outside to stop (Ctrl-C); checked before each iteration.
    stop: StopRequest,
}

impl std::fmt::Debug for Shaper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shaper")
            .field("config", &self.config)
            .field("push", &self.push)
            .field("selector", &self.selector.kind())
            .finish_non_exhaustive()
    }
}

/// Why an iteration ended the run early.
enum Fail {
    /// Stop the arm, log, end with [`StopRule::Aborted`].
    Abort(String),
    /// The recorder failed: stop the arm and return the error.
    Record(ControllerError),
}

impl From<ControllerError> for Fail {
    fn from(e: ControllerError) -> Self {
        Fail::Abort(e.to_string())
    }
}

impl From<ServoError> for Fail {
    fn from(e: ServoError) -> Self {
        Fail::Abort(e.to_string())
    }
}

/// The mutable state of a run.
struct RunState<'r> {
    recorder: &'r mut dyn Recorder,
    wall0: Instant,
    rng: SeededRng,
    /// Cells the taps are done with (`tap.retap`).
    tap_memory: TapMemory,
    monitor: TerminationMonitor,
    iterations: Vec<IterationRecord>,
    actions: Vec<ActionRecord>,
    /// The iteration in progress, and its image.
    current: Option<(IterationRecord, Arc<RgbImage>)>,
    /// The plant's wall times when the iteration in progress started.
    plant_wall0: Option<PlantWallTimes>,
    k: u32,
}

impl RunState<'_> {
    fn emit(&mut self, sim_s: f64, kind: EventKind) -> Result<(), Fail> {
        let event = Event {
            wall_s: self.wall0.elapsed().as_secs_f64(),
            sim_s,
            kind,
        };
        self.recorder.event(&event).map_err(Fail::Record)
    }

    /// Records the iteration in progress, if any.
    fn close_iteration(
        &mut self,
        sim_end_s: f64,
        plant_wall: Option<PlantWallTimes>,
        note: Option<String>,
    ) -> Result<(), Fail> {
        if let Some((mut rec, image)) = self.current.take() {
            rec.sim_end_s = sim_end_s;
            if let (Some(a), Some(b)) = (self.plant_wall0, plant_wall) {
                rec.wall.physics_s = Some(b.physics.saturating_sub(a.physics).as_secs_f64());
                rec.wall.render_s = Some(b.render.saturating_sub(a.render).as_secs_f64());
                rec.wall.frames = Some([b.frames - a.frames, b.sand_frames - a.sand_frames]);
            }
            if note.is_some() {
                rec.note = note;
            }
            self.recorder
                .iteration(&rec, &image)
                .map_err(Fail::Record)?;
            self.iterations.push(rec);
        }
        Ok(())
    }
}

impl Shaper {
    /// A controller for `config`, with `params` (validated) and the workspace polygon.
    /// [`Selection::Interactive`] asks on the terminal ([`TerminalOperator::stdio`]) unless
    /// [`with_operator`](Self::with_operator) gives another operator.
    pub fn new(config: RunConfig, params: Params, workspace: Workspace) -> Result<Self> {
        let vision = Vision::new(params.clone(), workspace)?;
        let executor = Executor::new(params.servo.clone(), vision.clone());
        let mut policy_params = params.policy.clone();
        policy_params.orientation = config.orientation;
        let push = PushPolicy::new(policy_params);
        let selector: Box<dyn ActionSelector> = match config.select {
            Selection::Schedule => Box::new(ScheduleSelector::new(config.protocol())),
            Selection::Auto => Box::new(AutoSelector::new(config.alpha, config.strategy)?),
            Selection::Interactive => Box::new(InteractiveSelector::new(Box::new(
                TerminalOperator::stdio(),
            ))),
        };
        Ok(Self {
            config,
            params,
            vision,
            executor,
            push,
            selector,
            stop: StopRequest::new(),
        })
    }

    /// A controller for a scene: its protocol with `options` applied ([`RunConfig::from_scene`]),
    /// its workspace polygon, and its robot's speeds, heights, home pixel and mounting
    /// ([`crate::params::ServoParams::apply_scene`]) in `params.servo`.
    pub fn from_scene(scene: &Scene, mut params: Params, options: &RunOptions) -> Result<Self> {
        params.servo.apply_scene(&scene.robot, &scene.camera);
        let config = RunConfig::from_scene(scene, &params, options);
        let workspace = Workspace::polygon(scene.workspace_px.clone())?;
        Self::new(config, params, workspace)
    }

    /// Uses `operator` to select actions (and switches the run to [`Selection::Interactive`]).
    pub fn with_operator(mut self, operator: Box<dyn Operator>) -> Self {
        self.selector = Box::new(InteractiveSelector::new(operator));
        self.config.select = Selection::Interactive;
        self
    }

    /// Uses another selector (its [`ActionSelector::kind`] is recorded).
    pub fn with_selector(mut self, selector: Box<dyn ActionSelector>) -> Self {
        self.config.select = selector.kind();
        self.selector = selector;
        self
    }

    /// Loads the learned push strategy's network.
    pub fn with_push_model(mut self, model: Box<dyn PushModel>) -> Self {
        self.push = std::mem::replace(&mut self.push, PushPolicy::new(self.params.policy.clone()))
            .with_model(model);
        self
    }

    /// Records the attached push model's identity in the run's configuration (and so in
    /// `summary.json`).
    pub fn with_push_model_sha256(mut self, sha256: String) -> Self {
        self.config.push_model_sha256 = Some(sha256);
        self
    }

    /// The run's configuration.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The vision pipeline.
    pub fn vision(&self) -> &Vision {
        &self.vision
    }

    /// The executor.
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// Stops the run when `stop` is requested: checked before each iteration; pair it with
    /// [`crate::plant::interrupt::Interruptible`] so that the leg in flight stops at once.
    /// The run then ends with [`StopRule::Interrupted`] and its record is finished as usual.
    pub fn with_stop_request(mut self, stop: StopRequest) -> Self {
        self.stop = stop;
        self
    }

    /// Checks what can be checked before any work: a learned strategy needs its model.
    pub fn check_ready(&self) -> Result<()> {
        let learned_needed = self.config.strategy == PushStrategy::Learned
            && self.config.select != Selection::Interactive;
        if learned_needed && !self.push.has_model() {
            return Err(ControllerError::NoPushModel);
        }
        Ok(())
    }

    /// Runs the experiment towards `desired` (`I*`) on `plant`, recording into `recorder`
    /// (module doc). The arm is stopped when this returns, whatever happened.
    pub fn run<P: Plant + ?Sized>(
        &mut self,
        plant: &mut P,
        desired: &RgbImage,
        recorder: &mut dyn Recorder,
    ) -> Result<RunSummary> {
        self.check_ready()?;
        let wall0 = Instant::now();
        let sim0_s = plant.now_s();
        let desired_frame = self.vision.frame(desired)?;
        recorder.start(&self.config, desired)?;
        let mut state = RunState {
            recorder,
            wall0,
            rng: seeded_rng(self.config.seed),
            tap_memory: TapMemory::default(),
            monitor: TerminationMonitor::new(self.config.termination),
            iterations: Vec::new(),
            actions: Vec::new(),
            current: None,
            plant_wall0: None,
            k: 0,
        };
        let result = self.run_inner(plant, &desired_frame, &mut state, sim0_s);
        // Whatever happened, leave the arm still.
        let _ = plant.stop();
        let now_s = plant.now_s();
        let termination = match result {
            Ok(t) => t,
            Err(Fail::Record(e)) => return Err(e),
            Err(Fail::Abort(reason)) => {
                let k = state.k.max(1);
                // A failure while a stop was requested is the stop (the plant refused to move).
                let rule = if self.stop.requested().is_some() {
                    StopRule::Interrupted
                } else {
                    StopRule::Aborted
                };
                match state.emit(
                    now_s,
                    EventKind::Aborted {
                        k,
                        reason: reason.clone(),
                    },
                ) {
                    Err(Fail::Record(e)) => return Err(e),
                    _ => {
                        if let Err(Fail::Record(e)) =
                            state.close_iteration(now_s, wall_times(plant), Some(reason.clone()))
                        {
                            return Err(e);
                        }
                    }
                }
                Termination {
                    rule,
                    k,
                    detail: reason,
                }
            }
        };
        let finished = EventKind::Finished {
            termination: termination.clone(),
        };
        if let Err(Fail::Record(e)) = state.emit(now_s, finished) {
            return Err(e);
        }
        let summary = RunSummary {
            scene: self.config.scene.clone(),
            strategy: self.config.strategy,
            select: self.config.select,
            seed: self.config.seed,
            alpha: self.config.alpha,
            orientation: self.config.orientation,
            errors: state.monitor.errors().to_vec(),
            actions: state.actions,
            termination,
            rules_fired: state.monitor.fired().to_vec(),
            wall_secs: wall0.elapsed().as_secs_f64(),
            sim_secs: now_s - sim0_s,
            iterations: state.iterations,
            config: self.config.clone(),
            params: self.params.clone(),
        };
        state.recorder.finish(&summary)?;
        Ok(summary)
    }

    fn run_inner<P: Plant + ?Sized>(
        &mut self,
        plant: &mut P,
        desired: &Frame,
        state: &mut RunState<'_>,
        sim0_s: f64,
    ) -> Result<Termination, Fail> {
        state.emit(
            sim0_s,
            EventKind::Started {
                scene: self.config.scene.clone(),
                seed: self.config.seed,
            },
        )?;
        self.executor
            .execute(plant, &home_plan(self.executor.params()))?;
        state.emit(plant.now_s(), EventKind::Homed)?;
        loop {
            if let Some(reason) = self.stop.requested() {
                return Err(Fail::Abort(format!(
                    "interrupted (stop request {reason}) before iteration {}",
                    state.k + 1
                )));
            }
            state.k += 1;
            if let Some(t) = self.iteration(plant, desired, state)? {
                return Ok(t);
            }
        }
    }

    /// Stops the arm, settles, and waits for a frame captured after settling.
    fn observe<P: Plant + ?Sized>(&self, plant: &mut P) -> Result<CameraFrame, ServoError> {
        let leg = LegName::Observe;
        let plant_err = |source| ServoError::Plant { leg, source };
        settle_or_pause(plant, self.params.servo.hardware_settle_s).map_err(plant_err)?;
        let settled_s = plant.now_s();
        let timeout_s = self.params.servo.camera_timeout_s;
        let mut ticks = 0u64;
        loop {
            let frame = plant.latest_frame().map_err(plant_err)?;
            if frame.time_s >= settled_s - FRAME_TIME_TOLERANCE_S {
                return Ok(frame);
            }
            let now_s = plant.now_s();
            if now_s - settled_s > timeout_s {
                return Err(ServoError::CameraStopped {
                    leg,
                    silent_s: now_s - frame.time_s,
                    last_sequence: frame.sequence,
                });
            }
            if ticks as f64 * OBSERVE_TICK_GUARD_S > timeout_s * 4.0 || !now_s.is_finite() {
                return Err(ServoError::ClockStuck { leg, now_s, ticks });
            }
            plant.wait_control_period().map_err(plant_err)?;
            ticks += 1;
        }
    }

    /// One iteration; `Some` when the run ends at it.
    fn iteration<P: Plant + ?Sized>(
        &mut self,
        plant: &mut P,
        desired: &Frame,
        state: &mut RunState<'_>,
    ) -> Result<Option<Termination>, Fail> {
        let k = state.k;
        let sim_start_s = plant.now_s();
        state.plant_wall0 = wall_times(plant);
        let t = Instant::now();
        let frame = self.observe(plant)?;
        let t_vision = Instant::now();
        let current = self.vision.frame(&frame.image)?;
        let error = self.vision.image_error(&current, desired)?;
        let tool_px = current.tool().centroid_px();
        let mut wall = WallTimes {
            observe_s: t.elapsed().as_secs_f64(),
            vision_s: t_vision.elapsed().as_secs_f64(),
            ..WallTimes::default()
        };
        state.current = Some((
            IterationRecord {
                k,
                error,
                observed_s: frame.time_s,
                tool_px,
                selected: None,
                action: None,
                push: None,
                tap: None,
                execution: None,
                note: None,
                wall,
                sim_start_s,
                sim_end_s: sim_start_s,
            },
            frame.image,
        ));
        let now_s = plant.now_s();
        state.emit(now_s, EventKind::Observed { k, error, tool_px })?;
        let fired_before = state.monitor.fired().len();
        let stop = state.monitor.observe(error);
        let new_firings: Vec<RuleFiring> = state.monitor.fired()[fired_before..].to_vec();
        for firing in new_firings {
            state.emit(now_s, EventKind::RuleFired { firing })?;
        }
        if let Some(f) = stop {
            let detail = match f.rule {
                StopRule::MaxIterations => format!(
                    "{} actions made (max_iterations); e_{k} = {error:.4}",
                    k - 1
                ),
                StopRule::Target => format!(
                    "e_{k} = {error:.4} <= target {}",
                    self.config.termination.target_error
                ),
                _ => format!(
                    "e_{k} = {error:.4} vs e_{} = {:.4}",
                    k - 1,
                    f.previous_error.unwrap_or(f64::NAN)
                ),
            };
            state.close_iteration(now_s, wall_times(plant), None)?;
            return Ok(Some(Termination {
                rule: f.rule,
                k,
                detail,
            }));
        }

        // Decide.
        let t = Instant::now();
        let ctx = SelectionContext {
            k,
            error,
            vision: &self.vision,
            current: &current,
            desired,
            learned_available: self.push.has_model(),
        };
        let selected = self.selector.select(&ctx)?;
        state.emit(now_s, EventKind::Selected { k, selected })?;
        let (action, strategy, push_record, tap_target) = match selected.choice {
            Choice::Stop => {
                if let Some((rec, _)) = state.current.as_mut() {
                    rec.selected = Some(selected);
                }
                state.close_iteration(now_s, wall_times(plant), Some("operator stop".into()))?;
                return Ok(Some(Termination {
                    rule: StopRule::Operator,
                    k,
                    detail: "the operator stopped the run".into(),
                }));
            }
            Choice::Tap => match decide_tap(
                &self.vision,
                &current,
                desired,
                &mut state.tap_memory,
                &mut state.rng,
            )? {
                TapOutcome::Tap { action, target } => (action, None, None, Some(target)),
                TapOutcome::Nothing { reason } => {
                    return self.nothing(state, wall_times(plant), now_s, selected, reason);
                }
            },
            Choice::Push(strategy) => {
                state.tap_memory.another_action();
                match self
                    .push
                    .decide(strategy, &self.vision, &current, desired, &mut state.rng)?
                {
                    PushOutcome::Push(choice) => {
                        let choice = *choice;
                        let record = PushRecord {
                            features: choice.features,
                            farthest: choice.farthest,
                            draws: choice.draws,
                        };
                        (choice.action, Some(strategy), Some(record), None)
                    }
                    PushOutcome::Nothing { reason } => {
                        return self.nothing(state, wall_times(plant), now_s, selected, reason);
                    }
                }
            }
        };
        let size_px = [current.width_px(), current.height_px()];
        let (executed, clipped) = action.clipped(
            self.vision.workspace(),
            size_px,
            self.executor.params().image_margin_px,
        )?;
        let plan = plan_action(
            self.executor.params(),
            self.vision.workspace(),
            size_px,
            &executed,
            Some(current.sand_mask()),
        )?;
        let action_record = ActionRecord {
            k,
            action: executed,
            strategy,
            clipped,
            requested: clipped.then_some(action),
            approach_px: plan.approach_px,
        };
        wall.decide_s = t.elapsed().as_secs_f64();
        wall.vision_s += wall.decide_s;
        if let Some((rec, _)) = state.current.as_mut() {
            rec.selected = Some(selected);
            rec.action = Some(action_record.clone());
            rec.push = push_record;
            rec.tap = tap_target;
            rec.wall = wall;
        }
        state.actions.push(action_record.clone());
        state.emit(
            now_s,
            EventKind::Decided {
                action: action_record,
            },
        )?;

        // Execute.
        let t = Instant::now();
        let report = self.executor.execute(plant, &plan);
        wall.execute_s = t.elapsed().as_secs_f64();
        if let Ok(r) = &report {
            wall.vision_s += r.detect_wall_s;
        }
        if let Some((rec, _)) = state.current.as_mut() {
            rec.wall = wall;
        }
        let report = report?;
        for leg in &report.legs {
            state.emit(
                leg.end_s,
                EventKind::Leg {
                    k,
                    leg: leg.clone(),
                },
            )?;
        }
        let end_s = plant.now_s();
        state.emit(
            end_s,
            EventKind::Executed {
                k,
                duration_s: report.duration_s(),
            },
        )?;
        if let Some((rec, _)) = state.current.as_mut() {
            rec.execution = Some(report);
        }
        state.close_iteration(end_s, wall_times(plant), None)?;
        Ok(None)
    }

    /// Ends the run because the policy found nothing to do.
    fn nothing(
        &self,
        state: &mut RunState<'_>,
        plant_wall: Option<PlantWallTimes>,
        now_s: f64,
        selected: crate::policy::Selected,
        reason: String,
    ) -> Result<Option<Termination>, Fail> {
        let k = state.k;
        if let Some((rec, _)) = state.current.as_mut() {
            rec.selected = Some(selected);
        }
        state.emit(
            now_s,
            EventKind::NothingToDo {
                k,
                reason: reason.clone(),
            },
        )?;
        state.close_iteration(now_s, plant_wall, Some(reason.clone()))?;
        Ok(Some(Termination {
            rule: StopRule::NothingToDo,
            k,
            detail: reason,
        }))
    }
}

/// A frame stamped this close before the end of settling counts as after it, s.
const FRAME_TIME_TOLERANCE_S: f64 = 1e-9;
/// Nominal control period used to bound the wait for a fresh frame, s.
const OBSERVE_TICK_GUARD_S: f64 = 0.01;
