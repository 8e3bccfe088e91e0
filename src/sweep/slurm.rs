//! `sandservo sweep slurm`: an sbatch array script, one shard of the plan's cells per array
//! task, with time and memory requests derived from the plan. Slurm schedules; sandservo
//! only runs a shard (`sweep PLAN --shard I/N`) and skips what is already done.

use std::path::Path;

use anyhow::{Result, ensure};
use serde::{Deserialize, Serialize};

use super::plan::{Expansion, Plan};
use super::shard::Shard;

/// Most array tasks a script asks for (clusters may raise `MaxArraySize` this far).
pub const MAX_SHARDS: usize = 10_000;
/// Most array tasks when the plan does not say: Slurm's default `MaxArraySize` is 1001, so a
/// default script runs on a default cluster.
pub const DEFAULT_MAX_SHARDS: usize = 1000;
/// Minutes a run is budgeted before its iterations (settling the sand, making `I*`, loading
/// the model): the full-size scenes take 15-40 s here, so this is a 1.5x-4x margin.
pub const SETUP_MINUTES: f64 = 1.0;
/// Minutes a run is budgeted per iteration: the full-size scenes take 5-10 s an iteration on
/// this project's 2-core CI machine, so this is a 3x-6x margin for slower nodes.
pub const MINUTES_PER_ITERATION: f64 = 0.5;
/// Minutes added to every task for start-up (reading the plan, expanding it).
pub const TASK_MARGIN_MINUTES: f64 = 5.0;

/// How the generated jobs are sized (the plan's `[slurm]` table; all optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSettings {
    /// Array tasks (shards); default: one per [`Self::cells_per_task_default`] cells, at
    /// least one, at most the cells.
    pub shards: Option<usize>,
    /// Cores per task: one run per core (`--cpus-per-task`).
    pub cpus_per_task: u32,
    /// Minutes one run is budgeted (default: [`SETUP_MINUTES`] +
    /// [`MINUTES_PER_ITERATION`] x the largest iteration budget of the plan's scenes).
    pub minutes_per_run: Option<f64>,
    /// Memory one run is budgeted, MiB: a run of `push_c` peaks at 0.29 GiB resident here
    /// (`/usr/bin/time -v`), so 1 GiB by default.
    pub memory_per_run_mb: u64,
    /// `--partition` (default: the cluster's default partition).
    pub partition: Option<String>,
    /// Further `#SBATCH` options, as written (`--account=lab`, `--qos=short`).
    pub sbatch_options: Vec<String>,
    /// Shell lines run before sandservo in each task (`module load opencv`, `export ...`):
    /// what the cluster's nodes need to find the libraries the binary links.
    pub setup: Vec<String>,
    /// Cells per task when `shards` is not given.
    pub cells_per_task_default: usize,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        Self {
            shards: None,
            cpus_per_task: 1,
            minutes_per_run: None,
            memory_per_run_mb: 1024,
            partition: None,
            sbatch_options: Vec::new(),
            setup: Vec::new(),
            cells_per_task_default: 8,
        }
    }
}

impl SlurmSettings {
    /// Checks the numbers and that nothing would break out of an `#SBATCH` line.
    pub fn check(&self) -> Result<()> {
        if let Some(n) = self.shards {
            ensure!(
                (1..=MAX_SHARDS).contains(&n),
                "slurm.shards = {n}: want 1 to {MAX_SHARDS}"
            );
        }
        ensure!(
            (1..=256).contains(&self.cpus_per_task),
            "slurm.cpus_per_task = {}: want 1 to 256",
            self.cpus_per_task
        );
        if let Some(m) = self.minutes_per_run {
            ensure!(
                m.is_finite() && m > 0.0 && m <= 10_000.0,
                "slurm.minutes_per_run = {m}: want more than 0 and at most 10000"
            );
        }
        ensure!(
            (64..=1 << 24).contains(&self.memory_per_run_mb),
            "slurm.memory_per_run_mb = {}: want 64 to 16777216",
            self.memory_per_run_mb
        );
        ensure!(
            (1..=MAX_SHARDS).contains(&self.cells_per_task_default),
            "slurm.cells_per_task_default = {}: want 1 to {MAX_SHARDS}",
            self.cells_per_task_default
        );
        let line_safe = |what: &str, s: &str| {
            ensure!(
                !s.is_empty() && !s.chars().any(|c| c.is_control() || c == '\''),
                "slurm.{what} `{s}`: empty, or holds a control character or a quote"
            );
            Ok(())
        };
        if let Some(p) = &self.partition {
            line_safe("partition", p)?;
            ensure!(
                !p.chars().any(char::is_whitespace),
                "slurm.partition `{p}`: a partition name has no spaces"
            );
        }
        for l in &self.setup {
            ensure!(
                !l.chars().any(|c| c.is_control()),
                "slurm.setup `{l}`: one shell line each, without control characters"
            );
        }
        for o in &self.sbatch_options {
            line_safe("sbatch_options", o)?;
            ensure!(
                o.starts_with('-'),
                "slurm.sbatch_options `{o}`: an sbatch option starts with `-`"
            );
        }
        Ok(())
    }
}

/// A generated array job.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// The script's text.
    pub text: String,
    /// Array tasks.
    pub shards: usize,
    /// `--time` per task, minutes.
    pub minutes_per_task: u64,
    /// `--mem` per task, MiB.
    pub memory_mb: u64,
}

/// Writes the array script for `plan` (already expanded), whose tasks run `binary` on
/// `plan_file` (the resolved plan, which must not change while they run) and write into
/// `out` (all absolute: tasks start elsewhere).
pub fn script(
    plan: &Plan,
    expansion: &Expansion,
    shards: Option<usize>,
    binary: &Path,
    plan_file: &Path,
    out: &Path,
) -> Result<Script> {
    let s = &plan.slurm;
    let cells = expansion.cells.len();
    ensure!(cells > 0, "the plan has no cell");
    let shards = shards
        .or(s.shards)
        .unwrap_or_else(|| {
            cells
                .div_ceil(s.cells_per_task_default)
                .min(DEFAULT_MAX_SHARDS)
        })
        .clamp(1, cells);
    ensure!(
        shards <= MAX_SHARDS,
        "{shards} shards: at most {MAX_SHARDS}"
    );
    ensure!(
        binary.is_absolute() && out.is_absolute() && plan_file.is_absolute(),
        "the binary and the sweep folder must be absolute paths (the tasks start elsewhere)"
    );
    // The budgets as run: a setting may change a scene's.
    let largest_k = expansion
        .variants
        .iter()
        .map(|v| {
            plan.max_iterations
                .unwrap_or(v.scene.protocol.max_iterations)
        })
        .max()
        .unwrap_or(1);
    let per_run = s
        .minutes_per_run
        .unwrap_or(SETUP_MINUTES + MINUTES_PER_ITERATION * f64::from(largest_k));
    // The largest shard, run `cpus_per_task` at a time.
    let largest_shard = (0..shards)
        .map(|i| {
            Shard {
                index: i,
                count: shards,
            }
            .range(cells)
            .len()
        })
        .max()
        .unwrap_or(0);
    let rounds = largest_shard.div_ceil(s.cpus_per_task as usize);
    let minutes = (rounds as f64 * per_run + TASK_MARGIN_MINUTES).ceil() as u64;
    let memory_mb = s.memory_per_run_mb * u64::from(s.cpus_per_task);
    let quote = |p: &Path| -> Result<String> {
        let s = p.to_string_lossy();
        ensure!(
            !s.chars().any(|c| c.is_control() || c == '\''),
            "path {s} holds a control character or a quote"
        );
        Ok(format!("'{s}'"))
    };
    let out_q = quote(out)?;
    let logs = out.join(super::run::LOGS_DIR);
    // `#SBATCH` lines are not shell: no quoting there, so no spaces, and `%` is Slurm's.
    ensure!(
        !logs
            .to_string_lossy()
            .chars()
            .any(|c| c.is_whitespace() || c == '%'),
        "the sweep folder {} holds a space or a `%`, which an #SBATCH --output line cannot \
         carry: choose another",
        out.display()
    );
    let mut text = String::new();
    text.push_str("#!/bin/bash\n");
    text.push_str(&format!(
        "# Written by `sandservo sweep slurm` for plan `{}`: {cells} runs in {shards} array \
         tasks.\n# Submit: sbatch {}\n# After a failure, a time-out or a cancellation, submit it \
         again: finished runs are skipped,\n# interrupted ones redone. Then: sandservo sweep merge \
         {out_q}\n",
        plan.name,
        quote(&out.join(super::run::SCRIPT_FILE))?,
    ));
    text.push_str(&format!("#SBATCH --job-name=sandservo-{}\n", plan.name));
    text.push_str(&format!("#SBATCH --array=0-{}\n", shards - 1));
    text.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus_per_task));
    text.push_str(&format!("#SBATCH --mem={memory_mb}M\n"));
    text.push_str(&format!(
        "#SBATCH --time={}:{:02}:00\n",
        minutes / 60,
        minutes % 60
    ));
    // Per-task logs: %A the array job, %a the task.
    text.push_str(&format!(
        "#SBATCH --output={}/%A_%a.out\n",
        logs.to_string_lossy()
    ));
    if let Some(p) = &s.partition {
        text.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    for o in &s.sbatch_options {
        text.push_str(&format!("#SBATCH {o}\n"));
    }
    text.push_str("set -euo pipefail\n");
    for l in &s.setup {
        text.push_str(l);
        text.push('\n');
    }
    text.push_str(&format!(
        "\
         # The shard count is fixed here: a resubmitted subset (sbatch --array=2 ...) has a\n\
         # smaller SLURM_ARRAY_TASK_COUNT but must run the same slices.\n\
         shards={shards}\n\
         task=\"${{SLURM_ARRAY_TASK_ID:?not an array task: submit this script with sbatch}}\"\n\
         if [ \"${{SLURM_ARRAY_TASK_COUNT:-$shards}}\" != \"$shards\" ]; then\n\
         \x20 echo \"array of $SLURM_ARRAY_TASK_COUNT tasks (a resubmitted subset): shard $task of $shards\" >&2\n\
         fi\n\
         exec {} sweep {} --out {out_q} --shard \"$task/$shards\" --jobs \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        quote(binary)?,
        quote(plan_file)?,
    ));
    Ok(Script {
        text,
        shards,
        minutes_per_task: minutes,
        memory_mb,
    })
}
