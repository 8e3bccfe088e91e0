//! The numbers a run's report plots and tabulates (`report_data.json`), taken from the run's
//! record and ground truth only, so that what the page shows is what the run logged.

use sandservo_controller::policy::Action;
use sandservo_controller::shaping::{RunSummary, StopRule};
use sandservo_scenes::TerminationRule;
use serde::{Deserialize, Serialize};

use crate::truth::TruthRecord;

/// One action, as the report's table shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionRow {
    /// The iteration whose image `I_k` the action was decided on.
    pub k: u32,
    /// `push` or `tap`.
    pub kind: String,
    /// The push strategy, for a push.
    pub strategy: Option<String>,
    /// Push start `S` (or tap pixel `T`), px.
    pub from_px: [f64; 2],
    /// Push end `E`, px (a tap: `None`).
    pub to_px: Option<[f64; 2]>,
    /// Whether clipping into the workspace moved it.
    pub clipped: bool,
    /// Plant seconds the execution took (`None` when it did not run).
    pub execute_sim_s: Option<f64>,
    /// Wall seconds of the iteration: observe, decide, execute.
    pub observe_wall_s: f64,
    /// Deciding (selection and policy), wall s.
    pub decide_wall_s: f64,
    /// Executing (servoing, and the simulator's physics and rendering), wall s.
    pub execute_wall_s: f64,
}

/// Everything the report plots, in the order of `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReportData {
    /// Scene name.
    pub scene: String,
    /// The protocol's push strategy, as logged.
    pub strategy: String,
    /// The controller's seed.
    pub seed: u64,
    /// The protocol's termination rule (`strict`, `relaxed` or `budget`).
    pub termination_rule: String,
    /// The attached push model's SHA-256 (`summary.json`'s `config.push_model_sha256`), when
    /// one was loaded.
    #[serde(default)]
    pub push_model_sha256: Option<String>,
    /// How the run ended, in words.
    pub termination: String,
    /// `k = 1..K` of the errors.
    pub k: Vec<u32>,
    /// `e_k`, exactly `summary.json`'s `errors`.
    pub error: Vec<f64>,
    /// The error curve is solid up to this `k` (the protocol's rule fired there and the run
    /// went on, `keep_going`) and dashed after; the last `k` when it never fired.
    pub solid_until_k: u32,
    /// Every firing of the strict, relaxed and target rules: `(rule, k)`.
    pub rules_fired: Vec<(String, u32)>,
    /// Ground truth: sand-mask IoU with the desired state at each `k` (empty without).
    pub iou: Vec<f64>,
    /// Ground truth: heightmap RMS error to the desired state at each `k`, mm.
    pub height_rms_mm: Vec<f64>,
    /// Ground truth: the same at the shape scale (10 mm box means) at each `k`, mm.
    #[serde(default)]
    pub shape_rms_mm: Vec<f64>,
    /// The actions.
    pub actions: Vec<ActionRow>,
    /// Wall seconds of the loop (without the set-up).
    pub wall_s: f64,
    /// Plant seconds of the run.
    pub sim_s: f64,
}

/// The name an enum value has in the run records (its serde name: `max`, `strict`, ...).
pub fn serde_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

impl RunReportData {
    /// The report's numbers for a run.
    pub fn new(summary: &RunSummary, truth: Option<&TruthRecord>) -> Self {
        let n = summary.errors.len();
        let k: Vec<u32> = (1..=n as u32).collect();
        let t = &summary.config.termination;
        let protocol_rule = match t.rule {
            TerminationRule::Strict => Some(StopRule::Strict),
            TerminationRule::Relaxed => Some(StopRule::Relaxed),
            TerminationRule::Budget => None,
        };
        let solid_until_k = protocol_rule
            .and_then(|rule| summary.rules_fired.iter().find(|f| f.rule == rule))
            .map_or(n as u32, |f| f.k.min(n as u32));
        let actions = summary
            .iterations
            .iter()
            .filter_map(|it| {
                let a = it.action.as_ref()?;
                let (kind, from_px, to_px) = match a.action {
                    Action::Push {
                        start_px, end_px, ..
                    } => ("push", start_px, Some(end_px)),
                    Action::Tap { at_px } => ("tap", at_px, None),
                };
                Some(ActionRow {
                    k: it.k,
                    kind: kind.into(),
                    strategy: a.strategy.as_ref().map(serde_name),
                    from_px,
                    to_px,
                    clipped: a.clipped,
                    execute_sim_s: it.execution.as_ref().map(|e| e.duration_s()),
                    observe_wall_s: it.wall.observe_s,
                    decide_wall_s: it.wall.decide_s,
                    execute_wall_s: it.wall.execute_s,
                })
            })
            .collect();
        RunReportData {
            scene: summary.scene.clone(),
            strategy: serde_name(&summary.strategy),
            seed: summary.seed,
            termination_rule: serde_name(&t.rule),
            push_model_sha256: summary.config.push_model_sha256.clone(),
            termination: format!(
                "{} at k = {}: {}",
                serde_name(&summary.termination.rule),
                summary.termination.k,
                summary.termination.detail
            ),
            k,
            error: summary.errors.clone(),
            solid_until_k,
            rules_fired: summary
                .rules_fired
                .iter()
                .map(|f| (serde_name(&f.rule), f.k))
                .collect(),
            iou: truth
                .map(|t| t.iou_per_iteration.clone())
                .unwrap_or_default(),
            height_rms_mm: truth
                .map(|t| t.height_rms_mm_per_iteration.clone())
                .unwrap_or_default(),
            shape_rms_mm: truth
                .map(|t| t.shape_rms_mm_per_iteration.clone())
                .unwrap_or_default(),
            actions,
            wall_s: summary.wall_secs,
            sim_s: summary.sim_secs,
        }
    }

    /// Whether ground truth was measured (a simulated run with a scripted desired state).
    pub fn has_truth(&self) -> bool {
        !self.iou.is_empty() || !self.height_rms_mm.is_empty()
    }
}
