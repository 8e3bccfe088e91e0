//! Sweep plans: the TOML a researcher writes, resolved into a self-contained [`Plan`] (scenes
//! and parameters inlined), and expanded into cells with stable ids.
//!
//! ```toml
//! name = "roi-padding"
//! scenes = ["push_small"]            # built-in names or TOML paths (relative to this file)
//! strategies = ["max", "average"]    # default: each scene's own
//! seeds = 3                          # 1..=3, or a list: [1, 5, 9]
//! max_iterations = 4                 # optional, as `run --max-iters`
//! termination = "budget"             # optional, as `run --termination`
//! params = "base.json"               # optional base params file (as `run --params`)
//!
//! [grid]                             # every combination of these values
//! "roi.padding_px" = [5, 10, 20]
//! "scene.protocol.alpha" = [0.5, 1.0]
//!
//! [[cases]]                          # and/or a list of override sets (crossed with the grid)
//! "termination.relaxed_max_increase" = 0.005
//! ```
//!
//! An override path names a field of the params file (`roi.padding_px`) or, under `scene.`,
//! a field of the scene (`scene.protocol.alpha`, `scene.material.friction`). Dotted TOML keys
//! without quotes (`roi.padding_px = [...]`) mean the same.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail, ensure};
use sandservo_controller::Params;
use sandservo_scenes::{
    MAX_SCENE_FILE_BYTES, PushStrategy, Scene, TerminationRule, read_text_capped,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use super::slurm::SlurmSettings;
use crate::report::serde_name;

/// Most cells a plan may expand to (bounds a typo's memory and run time: 100,000 runs of
/// 30 s are a month of one core).
pub const MAX_CELLS: usize = 100_000;
/// Most seeds a plan may name.
pub const MAX_SEEDS: usize = 10_000;
/// The resolved plan's format; part of every cell id.
pub const PLAN_FORMAT: u32 = 1;
/// Hex digits of a cell id (64 bits of SHA-256).
pub const ID_HEX_DIGITS: usize = 16;
/// Most bytes of scene copies a plan's settings may make (1 GiB).
pub const MAX_VARIANT_BYTES: usize = 1 << 30;
/// Override paths under this prefix change the scene; all others the params.
pub const SCENE_PREFIX: &str = "scene.";

/// The plan file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    name: String,
    #[serde(default)]
    description: String,
    scenes: Vec<String>,
    #[serde(default)]
    strategies: Vec<PushStrategy>,
    seeds: Seeds,
    #[serde(default)]
    max_iterations: Option<u32>,
    #[serde(default)]
    termination: Option<TerminationRule>,
    #[serde(default)]
    params: Option<PathBuf>,
    #[serde(default)]
    model: Option<PathBuf>,
    #[serde(default)]
    grid: toml::Table,
    #[serde(default)]
    cases: Vec<toml::Table>,
    #[serde(default)]
    slurm: SlurmSettings,
}

/// `seeds = N` (1..=N) or `seeds = [..]`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// One swept field and its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// The override path (`roi.padding_px`, `scene.protocol.alpha`).
    pub path: String,
    /// Its values, in the plan's order.
    pub values: Vec<Value>,
}

/// A resolved plan: everything a run needs, inlined, so that a sweep folder's `plan.json`
/// runs the same cells wherever and whenever it is read (the plan file, its scenes or its
/// params file may change afterwards).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// [`PLAN_FORMAT`].
    pub format: u32,
    /// The plan's name (job names, the default folder).
    pub name: String,
    /// What it studies.
    pub description: String,
    /// The scenes, loaded and validated.
    pub scenes: Vec<Scene>,
    /// The push strategies (empty: each scene's own).
    pub strategies: Vec<PushStrategy>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Iteration budget (default: each scene's).
    pub max_iterations: Option<u32>,
    /// Termination rule (default: each scene's).
    pub termination: Option<TerminationRule>,
    /// The base controller parameters (the params file's, else the defaults).
    pub params: Params,
    /// The learned strategy's model (absolute path; default: the shipped one).
    pub model: Option<PathBuf>,
    /// SHA-256 of the model (weights and description) the learned strategy loads, part of the
    /// ids of its cells: a retrained model makes new runs. Checked again when a resolved plan
    /// is read (the model file must not have changed under it).
    pub model_sha256: String,
    /// The grid's axes (crossed).
    pub grid: Vec<Axis>,
    /// Override sets crossed with the grid (empty: the grid alone).
    pub cases: Vec<BTreeMap<String, Value>>,
    /// How `sweep slurm` sizes its jobs.
    pub slurm: SlurmSettings,
}

/// One combination of overrides: path -> value, sorted by path.
pub type Setting = BTreeMap<String, Value>;

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cell {
    /// The stable id: the first [`ID_HEX_DIGITS`] hex digits of the SHA-256 of the run as the
    /// plan describes it: the scene with the overrides applied (without its description), the
    /// params that differ from the defaults, strategy, seed, budget, termination rule, the
    /// model's digest for the learned strategy, and the plan format. Not sandservo's version:
    /// after an upgrade that changes results, sweep into a new folder.
    pub id: String,
    /// Index into [`Expansion::variants`].
    pub variant: usize,
    /// Scene name.
    pub scene: String,
    /// Push strategy.
    pub strategy: PushStrategy,
    /// Seed.
    pub seed: u64,
}

/// A scene with one setting applied, and the params with it.
#[derive(Debug, Clone)]
pub struct Variant {
    /// Index of the scene in [`Plan::scenes`].
    pub scene_index: usize,
    /// Index of the setting in [`Expansion::settings`].
    pub setting: usize,
    /// The scene with the `scene.` overrides (shared with the plan's when there is none).
    pub scene: Arc<Scene>,
    /// The params with the other overrides.
    pub params: Params,
    /// SHA-256 of the scene (without its description and seed), part of the cells' ids. (Runs
    /// share a set-up by what it depends on: [`crate::sweep::Sweep::setup_pair`].)
    pub scene_digest: String,
    /// The params fields that differ from the defaults (what the id hashes).
    pub params_key: Value,
}

/// A plan expanded: its settings, the (scene, setting) variants and the cells, ordered
/// scene, seed, strategy, setting (so that a contiguous shard keeps a scene and seed's runs
/// together and shares their set-up).
#[derive(Debug, Clone)]
pub struct Expansion {
    /// The settings (grid x cases), in plan order.
    pub settings: Vec<Setting>,
    /// `variants[scene * settings.len() + setting]`.
    pub variants: Vec<Variant>,
    /// The cells.
    pub cells: Vec<Cell>,
}

impl Plan {
    /// Reads and resolves a plan: a TOML plan file, or a sweep folder's resolved `plan.json`.
    pub fn load(path: &Path) -> Result<Plan> {
        let text = read_text_capped(path, MAX_SCENE_FILE_BYTES)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("reading plan {}", path.display()))?;
        if path.extension().is_some_and(|e| e == "json") {
            let plan: Plan = serde_json::from_str(&text)
                .with_context(|| format!("resolved plan {}", path.display()))?;
            ensure!(
                plan.format == PLAN_FORMAT,
                "resolved plan {}: format {} (this sandservo reads format {PLAN_FORMAT})",
                path.display(),
                plan.format
            );
            plan.check()
                .with_context(|| format!("plan {}", path.display()))?;
            return Ok(plan);
        }
        let base = path.parent().unwrap_or(Path::new("."));
        Plan::from_toml(&text, base).with_context(|| format!("plan {}", path.display()))
    }

    /// Resolves a TOML plan; relative paths in it are taken from `base`.
    pub fn from_toml(text: &str, base: &Path) -> Result<Plan> {
        let file: PlanFile = toml::from_str(text)?;
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        let mut scenes = Vec::new();
        for name in &file.scenes {
            let as_path = resolve(Path::new(name));
            let scene = if as_path.exists() {
                crate::beds::load(&as_path.to_string_lossy())
            } else {
                crate::beds::load(name)
            }
            .with_context(|| format!("scene `{name}`"))?;
            scenes.push(scene);
        }
        let seeds = match file.seeds {
            Seeds::Count(n) => {
                ensure!(
                    (1..=MAX_SEEDS as u64).contains(&n),
                    "seeds = {n}: want 1 to {MAX_SEEDS}"
                );
                (1..=n).collect()
            }
            Seeds::List(list) => list,
        };
        let params = match &file.params {
            Some(p) => {
                let p = resolve(p);
                let text = read_text_capped(&p, MAX_SCENE_FILE_BYTES)
                    .map_err(anyhow::Error::msg)
                    .with_context(|| format!("reading params {}", p.display()))?;
                Params::from_json(&text).with_context(|| format!("params {}", p.display()))?
            }
            None => Params::default(),
        };
        let model = match &file.model {
            Some(m) => Some(
                std::path::absolute(resolve(m))
                    .with_context(|| format!("model {}", m.display()))?,
            ),
            None => None,
        };
        let model_sha256 = crate::models::model_sha256(model.as_deref()).with_context(|| {
            format!(
                "reading model {}",
                model.as_deref().unwrap_or(Path::new("(default)")).display()
            )
        })?;
        let mut grid = Vec::new();
        flatten_grid(&file.grid, "", &mut grid)?;
        let mut cases = Vec::new();
        for (i, case) in file.cases.iter().enumerate() {
            let mut flat = BTreeMap::new();
            flatten_case(case, "", &mut flat).with_context(|| format!("cases[{i}]"))?;
            cases.push(flat);
        }
        let plan = Plan {
            format: PLAN_FORMAT,
            name: file.name,
            description: file.description,
            scenes,
            strategies: file.strategies,
            seeds,
            max_iterations: file.max_iterations,
            termination: file.termination,
            params,
            model,
            model_sha256,
            grid,
            cases,
            slurm: file.slurm,
        };
        plan.check()?;
        Ok(plan)
    }

    /// Checks that the model the learned strategy would load is still the one the plan was
    /// resolved with (runs need this; merging and listing do not).
    pub fn check_model(&self) -> Result<()> {
        let now = crate::models::model_sha256(self.model.as_deref())
            .with_context(|| format!("reading the model {:?}", self.model))?;
        ensure!(
            now == self.model_sha256,
            "the model {} changed since the plan was resolved (its learned cells would not be \
             the runs their ids name): resolve the plan again from its TOML into a new folder",
            self.model
                .as_deref()
                .unwrap_or(Path::new(crate::models::DEFAULT_MODEL_PATH))
                .display()
        );
        Ok(())
    }

    /// Checks everything but the overrides' values (which [`Plan::expand`] applies).
    fn check(&self) -> Result<()> {
        ensure!(
            !self.name.trim().is_empty()
                && self
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)),
            "name `{}`: want ASCII letters, digits, `-`, `_` or `.` (it names jobs and folders)",
            self.name
        );
        ensure!(!self.scenes.is_empty(), "scenes: the plan names no scene");
        ensure!(!self.seeds.is_empty(), "seeds: the plan names no seed");
        ensure!(
            self.seeds.len() <= MAX_SEEDS,
            "seeds: {} listed, at most {MAX_SEEDS}",
            self.seeds.len()
        );
        for (i, s) in self.seeds.iter().enumerate() {
            ensure!(!self.seeds[..i].contains(s), "seeds: {s} is listed twice");
        }
        for (i, s) in self.strategies.iter().enumerate() {
            ensure!(
                !self.strategies[..i].contains(s),
                "strategies: `{}` is listed twice",
                serde_name(s)
            );
        }
        for (i, s) in self.scenes.iter().enumerate() {
            ensure!(
                !self.scenes[..i].iter().any(|o| o.name == s.name),
                "scenes: `{}` is listed twice",
                s.name
            );
            s.validate(Path::new(&format!("scene `{}`", s.name)))?;
        }
        if let Some(k) = self.max_iterations {
            ensure!(
                (1..=1000).contains(&k),
                "max_iterations = {k}: want 1 to 1000"
            );
        }
        self.params.validate().context("params")?;
        for (i, a) in self.grid.iter().enumerate() {
            check_path(&a.path)?;
            ensure!(
                !a.values.is_empty(),
                "grid `{}`: no value (give a list of at least one)",
                a.path
            );
            ensure!(
                !self.grid[..i].iter().any(|b| b.path == a.path),
                "grid `{}` is given twice",
                a.path
            );
            for c in &self.cases {
                ensure!(
                    !c.contains_key(&a.path),
                    "`{}` is both a grid axis and set in a case: one home for each value",
                    a.path
                );
            }
        }
        for c in &self.cases {
            for path in c.keys() {
                check_path(path)?;
            }
        }
        for path in self.setting_paths() {
            self.check_not_overridden(&path)?;
        }
        self.slurm.check()?;
        let settings = self.settings_count()?;
        let strategies = self.strategies.len().max(1);
        let cells = [self.scenes.len(), self.seeds.len(), strategies, settings]
            .iter()
            .try_fold(1usize, |acc, &n| acc.checked_mul(n))
            .filter(|&n| n <= MAX_CELLS);
        ensure!(
            cells.is_some(),
            "the plan expands to more than {MAX_CELLS} runs ({} scenes x {} seeds x {} strategies \
             x {settings} settings): split it",
            self.scenes.len(),
            self.seeds.len(),
            strategies
        );
        Ok(())
    }

    /// Refuses an override of what the plan sets itself (it would be ignored, yet make a new
    /// id): the seed, the name, and the strategy, budget or rule when the plan gives them.
    fn check_not_overridden(&self, path: &str) -> Result<()> {
        let plan_sets = |what: &str| format!("`{path}`: the plan's `{what}` sets it; sweep that");
        match path {
            "scene.seed" => bail!("{}", plan_sets("seeds")),
            "scene.name" | "scene.description" => {
                bail!("`{path}`: names the scene, not a run parameter")
            }
            "scene.protocol.strategy" if !self.strategies.is_empty() => {
                bail!("{}", plan_sets("strategies"))
            }
            "scene.protocol.max_iterations" if self.max_iterations.is_some() => {
                bail!("{}", plan_sets("max_iterations"))
            }
            "scene.protocol.termination" if self.termination.is_some() => {
                bail!("{}", plan_sets("termination"))
            }
            _ => Ok(()),
        }
    }

    fn settings_count(&self) -> Result<usize> {
        self.grid
            .iter()
            .map(|a| a.values.len())
            .chain(std::iter::once(self.cases.len().max(1)))
            .try_fold(1usize, |acc, n| acc.checked_mul(n))
            .filter(|&n| n <= MAX_CELLS)
            .with_context(|| format!("the grid and cases make more than {MAX_CELLS} settings"))
    }

    /// The settings: every grid point crossed with every case, grid-major in plan order.
    pub fn settings(&self) -> Result<Vec<Setting>> {
        self.settings_count()?;
        let mut out = vec![Setting::new()];
        for axis in &self.grid {
            out = out
                .iter()
                .flat_map(|s| {
                    axis.values.iter().map(move |v| {
                        let mut s = s.clone();
                        s.insert(axis.path.clone(), v.clone());
                        s
                    })
                })
                .collect();
        }
        if !self.cases.is_empty() {
            out = out
                .iter()
                .flat_map(|s| {
                    self.cases.iter().map(move |c| {
                        let mut s = s.clone();
                        s.extend(c.iter().map(|(k, v)| (k.clone(), v.clone())));
                        s
                    })
                })
                .collect();
        }
        Ok(out)
    }

    /// The override paths, grid axes first, then those of the cases (the table's columns).
    pub fn setting_paths(&self) -> Vec<String> {
        let mut paths: Vec<String> = self.grid.iter().map(|a| a.path.clone()).collect();
        for c in &self.cases {
            for k in c.keys() {
                if !paths.contains(k) {
                    paths.push(k.clone());
                }
            }
        }
        paths
    }

    /// Applies every setting to every scene (refusing a bad override with its path and
    /// value), and lists the cells with their ids. Refuses two cells that are the same run
    /// (a setting that repeats another, e.g. a value equal to the default given beside it).
    pub fn expand(&self) -> Result<Expansion> {
        let settings = self.settings()?;
        // Settings that change the scene each hold a copy of it: bound what that costs.
        let scene_settings = settings
            .iter()
            .filter(|s| s.keys().any(|k| k.starts_with(SCENE_PREFIX)))
            .count();
        let mut variants = Vec::with_capacity(self.scenes.len() * settings.len());
        for (scene_index, scene) in self.scenes.iter().enumerate() {
            let base = Arc::new(scene.clone());
            let base_bytes = serde_json::to_vec(&id_scene(scene))?;
            ensure!(
                base_bytes.len().saturating_mul(scene_settings) <= MAX_VARIANT_BYTES,
                "scene `{}` ({} KiB) changed by {scene_settings} settings: more than {} MiB of \
                 scene copies; split the plan",
                scene.name,
                base_bytes.len() / 1024,
                MAX_VARIANT_BYTES >> 20
            );
            let base_digest = hex(&Sha256::digest(&base_bytes));
            for (si, setting) in settings.iter().enumerate() {
                let (changed, params) = apply(scene, &self.params, setting).with_context(|| {
                    format!("scene `{}` with {}", scene.name, setting_label(setting))
                })?;
                let (scene, scene_digest) = match changed {
                    Some(s) => {
                        let digest = hex(&Sha256::digest(serde_json::to_vec(&id_scene(&s))?));
                        (Arc::new(s), digest)
                    }
                    None => (Arc::clone(&base), base_digest.clone()),
                };
                let params_key = non_default(
                    &serde_json::to_value(&params)?,
                    &serde_json::to_value(Params::default())?,
                );
                variants.push(Variant {
                    scene_index,
                    setting: si,
                    scene,
                    params,
                    scene_digest,
                    params_key,
                });
            }
        }
        let mut cells = Vec::new();
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for scene_index in 0..self.scenes.len() {
            for &seed in &self.seeds {
                // The plan's strategies, each with every setting; else each setting's own
                // (the scene's, or the one it sets).
                let runs: Vec<(PushStrategy, usize)> = if self.strategies.is_empty() {
                    (0..settings.len())
                        .map(|si| {
                            let v = &variants[scene_index * settings.len() + si];
                            (v.scene.protocol.strategy, si)
                        })
                        .collect()
                } else {
                    self.strategies
                        .iter()
                        .flat_map(|&st| (0..settings.len()).map(move |si| (st, si)))
                        .collect()
                };
                for (strategy, si) in runs {
                    let variant = scene_index * settings.len() + si;
                    let v = &variants[variant];
                    let id = self.cell_id(v, strategy, seed)?;
                    if let Some(&other) = seen.get(&id) {
                        let o: &Cell = &cells[other];
                        bail!(
                            "two cells are the same run (id {id}): scene `{}`, {}, seed {seed}, \
                             {} and scene `{}`, {}, seed {}, {}; drop one of the settings",
                            v.scene.name,
                            serde_name(&strategy),
                            setting_label(&settings[si]),
                            o.scene,
                            serde_name(&o.strategy),
                            o.seed,
                            setting_label(&settings[variants[o.variant].setting])
                        );
                    }
                    seen.insert(id.clone(), cells.len());
                    cells.push(Cell {
                        id,
                        variant,
                        scene: v.scene.name.clone(),
                        strategy,
                        seed,
                    });
                }
            }
        }
        Ok(Expansion {
            settings,
            variants,
            cells,
        })
    }

    fn cell_id(&self, v: &Variant, strategy: PushStrategy, seed: u64) -> Result<String> {
        #[derive(Serialize)]
        struct Key<'a> {
            format: u32,
            scene: &'a str,
            params: &'a Value,
            strategy: PushStrategy,
            seed: u64,
            max_iterations: Option<u32>,
            termination: Option<TerminationRule>,
            model_sha256: Option<&'a str>,
        }
        let key = Key {
            format: PLAN_FORMAT,
            scene: &v.scene_digest,
            params: &v.params_key,
            strategy,
            seed,
            max_iterations: self.max_iterations,
            termination: self.termination,
            // Only the learned strategy runs the model.
            model_sha256: (strategy == PushStrategy::Learned).then_some(self.model_sha256.as_str()),
        };
        let digest = Sha256::digest(serde_json::to_vec(&key)?);
        Ok(hex(&digest)[..ID_HEX_DIGITS].to_string())
    }
}

/// The scene as its runs see it: without its description (words) and seed (each run has its
/// own, from the plan's seeds).
fn id_scene(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.description.clear();
    s.seed = 0;
    s
}

/// The leaves of `value` that differ from `default` (`Value::Null` when none does): a run's
/// params as the plan and its base file set them, so that a field added to the params later,
/// with its default, does not change any id.
fn non_default(value: &Value, default: &Value) -> Value {
    match (value, default) {
        (Value::Object(v), Value::Object(d)) => {
            let diff: serde_json::Map<String, Value> = v
                .iter()
                .filter_map(|(k, x)| {
                    let sub = match d.get(k) {
                        Some(dx) => non_default(x, dx),
                        None => x.clone(),
                    };
                    (!sub.is_null()).then(|| (k.clone(), sub))
                })
                .collect();
            if diff.is_empty() {
                Value::Null
            } else {
                Value::Object(diff)
            }
        }
        (v, d) if v == d => Value::Null,
        (v, _) => v.clone(),
    }
}

impl Expansion {
    /// The setting of a cell.
    pub fn setting(&self, cell: &Cell) -> &Setting {
        &self.settings[self.variants[cell.variant].setting]
    }

    /// `scene, strategy, seed S, setting`: the cell in words, for logs and reports.
    pub fn describe(&self, cell: &Cell) -> String {
        format!(
            "{}, {}, seed {}, {}",
            cell.scene,
            serde_name(&cell.strategy),
            cell.seed,
            setting_label(self.setting(cell))
        )
    }
}

/// `path=value, path=value` (or `defaults` for the empty setting).
pub fn setting_label(setting: &Setting) -> String {
    if setting.is_empty() {
        return "defaults".into();
    }
    setting
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Lowercase hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn check_path(path: &str) -> Result<()> {
    let segments: Vec<&str> = path.split('.').collect();
    ensure!(
        segments.len() >= 2 && segments.iter().all(|s| !s.is_empty()),
        "`{path}`: an override path is `section.field` of the params file (`roi.padding_px`) \
         or `scene.section.field` of the scene"
    );
    Ok(())
}

fn flatten_grid(table: &toml::Table, prefix: &str, out: &mut Vec<Axis>) -> Result<()> {
    for (k, v) in table {
        let path = format!("{prefix}{k}");
        match v {
            toml::Value::Table(t) => flatten_grid(t, &format!("{path}."), out)?,
            toml::Value::Array(values) => out.push(Axis {
                path,
                values: values.iter().map(toml_to_json).collect::<Result<_>>()?,
            }),
            other => bail!(
                "grid `{path}` = {other}: a grid axis is a list of values (`[{other}]` for one)"
            ),
        }
    }
    Ok(())
}

fn flatten_case(table: &toml::Table, prefix: &str, out: &mut Setting) -> Result<()> {
    for (k, v) in table {
        let path = format!("{prefix}{k}");
        match v {
            toml::Value::Table(t) => flatten_case(t, &format!("{path}."), out)?,
            other => {
                out.insert(path, toml_to_json(other)?);
            }
        }
    }
    Ok(())
}

fn toml_to_json(v: &toml::Value) -> Result<Value> {
    Ok(match v {
        toml::Value::String(s) => Value::String(s.clone()),
        toml::Value::Integer(i) => Value::from(*i),
        toml::Value::Float(f) => serde_json::Number::from_f64(*f)
            .map(Value::Number)
            .with_context(|| format!("{f} is not a finite number"))?,
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::Datetime(d) => bail!("{d}: dates are not parameter values"),
        toml::Value::Array(a) => Value::Array(a.iter().map(toml_to_json).collect::<Result<_>>()?),
        toml::Value::Table(t) => Value::Object(
            t.iter()
                .map(|(k, v)| Ok((k.clone(), toml_to_json(v)?)))
                .collect::<Result<_>>()?,
        ),
    })
}

/// The params with a setting applied, and the scene when the setting changes it (each
/// through its serde form, so a typo'd field or a wrong type is refused by the same rules as a
/// scene or params file), validated.
pub fn apply(scene: &Scene, params: &Params, setting: &Setting) -> Result<(Option<Scene>, Params)> {
    if setting.is_empty() {
        return Ok((None, params.clone()));
    }
    let mut scene_value = serde_json::to_value(scene)?;
    let mut params_value = serde_json::to_value(params)?;
    let mut scene_changed = false;
    let mut params_changed = false;
    for (path, value) in setting {
        if let Some(rest) = path.strip_prefix(SCENE_PREFIX) {
            set_path(&mut scene_value, rest, value.clone())
                .with_context(|| format!("`{path}`: not a field of the scene"))?;
            scene_changed = true;
        } else {
            let section = path.split('.').next().unwrap_or_default();
            let sections: Vec<String> = params_value
                .as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default();
            ensure!(
                sections.iter().any(|s| s == section),
                "`{path}`: `{section}` is not a section of the params file (its sections: {}; \
                 scene fields go under `scene.`, e.g. `scene.protocol.alpha`)",
                sections.join(", ")
            );
            // A field the scene owns would be overwritten by the scene's: refused.
            if let Some((_, scene_field)) = sandservo_controller::params::ServoParams::SCENE_FIELDS
                .iter()
                .find(|(field, _)| path == field || path.starts_with(&format!("{field}.")))
            {
                bail!(
                    "`{path}`: the scene sets this for every run (its `{scene_field}`): sweep \
                     `scene.{}` instead",
                    scene_field.split(' ').next().unwrap_or(scene_field)
                );
            }
            set_path(&mut params_value, path, value.clone())
                .with_context(|| format!("`{path}`: not a field of the params file"))?;
            params_changed = true;
        }
    }
    let describe = || setting_label(setting);
    let scene = if scene_changed {
        let s: Scene = serde_json::from_value(scene_value)
            .with_context(|| format!("the scene with {}", describe()))?;
        s.validate(Path::new(&format!("the scene with {}", describe())))?;
        Some(s)
    } else {
        None
    };
    let params = if params_changed {
        let p: Params = serde_json::from_value(params_value)
            .with_context(|| format!("the params with {}", describe()))?;
        p.validate()
            .with_context(|| format!("the params with {}", describe()))?;
        p
    } else {
        params.clone()
    };
    Ok((scene, params))
}

/// Sets `root.a.b.c = value`; every segment but the last must name an existing object (so
/// that a typo in a section is caught here), the last may be new (a field left out of the
/// serde form; deserialization then refuses an unknown one).
fn set_path(root: &mut Value, path: &str, value: Value) -> Result<()> {
    let segments: Vec<&str> = path.split('.').collect();
    let (last, parents) = segments.split_last().context("empty path")?;
    let mut node = root;
    for (i, seg) in parents.iter().enumerate() {
        node = node
            .as_object_mut()
            .and_then(|o| o.get_mut(*seg))
            .filter(|v| v.is_object())
            .with_context(|| format!("no section `{}`", segments[..=i].join(".")))?;
    }
    node.as_object_mut()
        .context("not a section")?
        .insert((*last).to_string(), value);
    Ok(())
}
