//! Sweep plans without running anything: expansion into cells, stable ids, shards that
//! partition the cells, refused plans naming the problem, and the sbatch script.

use std::collections::BTreeSet;
use std::path::Path;

use proptest::prelude::*;
use sandservo::sweep::plan::MAX_CELLS;
use sandservo::sweep::slurm;
use sandservo::sweep::{Plan, Shard, Sweep};

fn plan(text: &str) -> anyhow::Result<Plan> {
    Plan::from_toml(text, Path::new("."))
}

fn ids(p: &Plan) -> Vec<String> {
    p.expand()
        .expect("plan expands")
        .cells
        .into_iter()
        .map(|c| c.id)
        .collect()
}

const BASE: &str = r#"
name = "t"
scenes = ["push_small", "tap_small"]
strategies = ["max", "average"]
seeds = [1, 2]
[grid]
"roi.padding_px" = [5, 10, 20]
[[cases]]
"termination.relaxed_max_increase" = 0.005
[[cases]]
"termination.relaxed_max_increase" = 0.01
"scene.protocol.alpha" = 0.5
"#;

#[test]
fn a_plan_expands_to_every_combination_once_scene_then_seed_major() {
    let p = plan(BASE).expect("plan");
    let e = p.expand().expect("expands");
    assert_eq!(e.cells.len(), 2 * 2 * 2 * 3 * 2);
    assert_eq!(e.settings.len(), 6);
    let mut seen = BTreeSet::new();
    for c in &e.cells {
        let s = e.setting(c);
        let key = (
            c.scene.clone(),
            format!("{:?}", c.strategy),
            c.seed,
            s["roi.padding_px"].to_string(),
            s["termination.relaxed_max_increase"].to_string(),
        );
        assert!(seen.insert(key), "a combination twice");
        // The second case also sets the scene's alpha; the first does not.
        assert_eq!(
            s.contains_key("scene.protocol.alpha"),
            s["termination.relaxed_max_increase"] == 0.01
        );
        let v = &e.variants[c.variant];
        assert_eq!(
            v.params.roi.padding_px.to_string(),
            s["roi.padding_px"].to_string()
        );
        let alpha = if s.contains_key("scene.protocol.alpha") {
            0.5
        } else {
            1.0
        };
        assert!((v.scene.protocol.alpha - alpha).abs() < 1e-12);
    }
    // Scene-major, then seed: a contiguous shard keeps a scene and seed together.
    let order: Vec<(String, u64)> = e.cells.iter().map(|c| (c.scene.clone(), c.seed)).collect();
    let mut sorted = order.clone();
    sorted.dedup();
    assert_eq!(
        sorted,
        vec![
            ("push_small".into(), 1),
            ("push_small".into(), 2),
            ("tap_small".into(), 1),
            ("tap_small".into(), 2)
        ]
    );
    assert_eq!(ids(&p).iter().collect::<BTreeSet<_>>().len(), e.cells.len());
}

#[test]
fn ids_are_stable_and_name_what_the_run_depends_on() {
    let a = plan(BASE).expect("plan");
    assert_eq!(
        ids(&a),
        ids(&plan(BASE).expect("plan")),
        "same plan, same ids"
    );
    assert!(
        ids(&a)
            .iter()
            .all(|id| id.len() == 16 && id.chars().all(|c| c.is_ascii_hexdigit()))
    );
    // Reordered values, one value more, one seed more: every earlier cell keeps its id.
    let grown = BASE
        .replace("[5, 10, 20]", "[20, 7, 5, 10]")
        .replace("seeds = [1, 2]", "seeds = [3, 2, 1]");
    let grown_ids: BTreeSet<String> = ids(&plan(&grown).expect("plan")).into_iter().collect();
    assert!(ids(&a).iter().all(|id| grown_ids.contains(id)));
    assert_eq!(grown_ids.len(), 2 * 2 * 3 * 4 * 2);
    // The plan's name and description are not part of a run.
    let renamed = BASE.replace("name = \"t\"", "name = \"other\"\ndescription = \"x\"");
    assert_eq!(ids(&a), ids(&plan(&renamed).expect("plan")));
    // What changes a run changes its id: the budget, the termination rule, a params value
    // given in a base file rather than the plan.
    for changed in [
        BASE.replace("seeds = [1, 2]", "seeds = [1, 2]\nmax_iterations = 3"),
        BASE.replace("seeds = [1, 2]", "seeds = [1, 2]\ntermination = \"budget\""),
    ] {
        let changed: BTreeSet<String> = ids(&plan(&changed).expect("plan")).into_iter().collect();
        assert!(ids(&a).iter().all(|id| !changed.contains(id)));
    }
    let dir = std::env::temp_dir().join(format!("sandservo-sweep-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    std::fs::write(
        dir.join("base.json"),
        r#"{"push": {"mean_distance_px": 30.0}}"#,
    )
    .expect("params file");
    let with_base = Plan::from_toml(
        &BASE.replace("seeds = [1, 2]", "seeds = [1, 2]\nparams = \"base.json\""),
        &dir,
    )
    .expect("plan with a base params file (relative to the plan)");
    assert!((with_base.params.push.mean_distance_px - 30.0).abs() < 1e-12);
    let with_base: BTreeSet<String> = ids(&with_base).into_iter().collect();
    assert!(ids(&a).iter().all(|id| !with_base.contains(id)));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_model_is_part_of_learned_runs_only_and_must_not_change_under_a_resolved_plan() {
    let dir = std::env::temp_dir().join(format!("sandservo-sweep-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for f in ["push_default.safetensors", "push_default.json"] {
        std::fs::copy(repo.join(f), dir.join(f)).expect("model copy");
    }
    let text = r#"
name = "m"
scenes = ["push_small"]
strategies = ["max", "learned"]
seeds = 1
model = "push_default.safetensors"
"#;
    let with_file = Plan::from_toml(text, &dir).expect("plan with a model file");
    let shipped = plan(&text.replace("model = \"push_default.safetensors\"", "")).expect("plan");
    // The same weights: the same ids, whether named or shipped.
    assert_eq!(ids(&with_file), ids(&shipped));
    let json = dir.join("plan.json");
    std::fs::write(&json, serde_json::to_string(&with_file).expect("json")).expect("write");
    // Retrain (here: change the description): the resolved plan is refused, and a plan
    // resolved anew keeps its max cell and makes a new learned cell.
    let meta = std::fs::read_to_string(dir.join("push_default.json")).expect("meta");
    std::fs::write(dir.join("push_default.json"), format!("{meta}\n")).expect("write");
    // Reading it back (to merge or list) is fine; running it is refused.
    let stale = Plan::load(&json).expect("a resolved plan reads back whatever the model");
    let msg = format!(
        "{:#}",
        stale.check_model().expect_err("stale model refused")
    );
    assert!(msg.contains("changed since the plan was resolved"), "{msg}");
    let again = ids(&Plan::from_toml(text, &dir).expect("plan"));
    assert_eq!(again[0], ids(&with_file)[0], "the max cell keeps its id");
    assert_ne!(
        again[1],
        ids(&with_file)[1],
        "the learned cell is a new run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scene_setting_of_the_strategy_runs_that_strategy() {
    // Without a plan-level list, each setting runs its own strategy.
    let p = plan(
        "name = \"t\"\nscenes = [\"push_small\"]\nseeds = 1\n[grid]\n\"scene.protocol.strategy\" = [\"max\", \"average\"]",
    )
    .expect("plan");
    let e = p.expand().expect("expands");
    let strategies: Vec<String> = e
        .cells
        .iter()
        .map(|c| format!("{:?}", c.strategy))
        .collect();
    assert_eq!(strategies, ["Max", "Average"]);
}

#[test]
fn cells_share_a_set_up_across_protocol_settings_and_a_bed_across_the_letters() {
    let p = plan(
        r#"
name = "share"
scenes = ["push_c", "push_e", "push_sigma"]
strategies = ["max"]
seeds = [1, 2]
[grid]
"scene.protocol.alpha" = [0.5, 1.0]
"#,
    )
    .expect("plan");
    let sweep = Sweep::new(p, Path::new("unused")).expect("expands");
    let cells = sweep.shard_cells(Shard::ALL);
    assert_eq!(cells.len(), 12);
    // The set-up does not read the protocol: the two alphas of a letter and seed share one.
    let pairs: BTreeSet<_> = cells.iter().map(|c| sweep.setup_pair(c)).collect();
    assert_eq!(pairs.len(), 6, "three letters x two seeds");
    assert!(sweep.setup_users(Shard::ALL).iter().all(|&u| u == 2));
    // The letters differ only in their target: one settled bed per seed, shared by three.
    let beds: Vec<_> = cells
        .iter()
        .map(|c| sweep.bed_share(Shard::ALL, c).expect("a bed"))
        .collect();
    assert!(
        beds.iter().all(|b| b.pairs == 3),
        "{:?}",
        beds.iter().map(|b| b.pairs)
    );
    let keys: BTreeSet<_> = beds.iter().map(|b| b.key.as_str()).collect();
    assert_eq!(keys.len(), 2, "one bed per seed");

    // A scene setting the set-up reads (the sand) makes set-ups and beds of its own.
    let p = plan(
        r#"
name = "friction"
scenes = ["push_c"]
strategies = ["max"]
seeds = [1]
[grid]
"scene.material.friction" = [0.5, 0.6]
"#,
    )
    .expect("plan");
    let sweep = Sweep::new(p, Path::new("unused")).expect("expands");
    let cells = sweep.shard_cells(Shard::ALL);
    assert_ne!(sweep.setup_pair(&cells[0]), sweep.setup_pair(&cells[1]));
    assert_eq!(
        sweep.bed_share(Shard::ALL, &cells[0]).expect("a bed").pairs,
        1
    );
}

#[test]
fn ids_ignore_a_scene_description_and_params_left_at_their_defaults() {
    let a = ids(&plan(BASE).expect("plan"));
    // A case that also sets a params field to its default value is the same run.
    let with_default = BASE.replace(
        "\"termination.relaxed_max_increase\" = 0.005\n",
        "\"termination.relaxed_max_increase\" = 0.005\n\"roi.min_area_px\" = 200\n",
    );
    assert_eq!(a, ids(&plan(&with_default).expect("plan")));
}

#[test]
fn a_result_with_no_error_reads_back() {
    // An aborted run that observed nothing has NaN errors: JSON writes null, and reads it back.
    let mut r: sandservo::sweep::run::CellResult = serde_json::from_value(serde_json::json!({
        "id": "x", "setting": {},
        "row": {"scene": "s", "strategy": "max", "seed": 1, "termination": "aborted",
                "k_end": 1, "actions": 0, "first_error": 0.5, "final_error": 0.5,
                "final_iou": null, "final_height_rms_mm": null, "final_shape_rms_mm": null,
                "sim_s": 0.0, "wall_s": 1.0},
        "best_error": 0.5, "attempts": 1, "shard": "0/1", "host": "h",
        "started_unix_s": 0.0, "finished_unix_s": 1.0, "experiment_wall_s": 1.0,
        "cell_wall_s": 1.0, "read_back": false
    }))
    .expect("result");
    r.row.first_error = f64::NAN;
    r.row.final_error = f64::NAN;
    r.best_error = f64::NAN;
    let text = serde_json::to_string(&r).expect("json");
    assert!(text.contains("\"best_error\":null"), "{text}");
    let back: sandservo::sweep::run::CellResult = serde_json::from_str(&text).expect("reads back");
    assert!(
        back.best_error.is_nan() && back.row.first_error.is_nan() && back.row.final_error.is_nan()
    );
}

#[test]
fn dotted_keys_without_quotes_mean_the_same_override() {
    let quoted = plan(BASE).expect("plan");
    let dotted = plan(&BASE.replace("\"roi.padding_px\"", "roi.padding_px")).expect("plan");
    assert_eq!(ids(&quoted), ids(&dotted));
}

#[test]
fn a_resolved_plan_reads_back_to_the_same_cells() {
    let p = plan(BASE).expect("plan");
    let dir = std::env::temp_dir().join(format!("sandservo-sweep-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let path = dir.join("plan.json");
    std::fs::write(&path, serde_json::to_string(&p).expect("json")).expect("write");
    let back = Plan::load(&path).expect("resolved plan loads");
    assert_eq!(back, p);
    assert_eq!(ids(&back), ids(&p));
    let _ = std::fs::remove_dir_all(&dir);
}

fn refused(text: &str, needle: &str) {
    let err = plan(text).and_then(|p| p.expand().map(|_| ()));
    let msg = format!("{:#}", err.expect_err(&format!("refused: {text}")));
    assert!(msg.contains(needle), "`{needle}` not in: {msg}");
}

#[test]
fn bad_plans_are_refused_naming_the_problem() {
    let head = "name = \"t\"\nscenes = [\"push_small\"]\nseeds = 1\n";
    refused(&format!("{head}colour = 1"), "unknown field `colour`");
    refused("name = \"t\"\nscenes = []\nseeds = 1", "no scene");
    refused("name = \"t\"\nscenes = [\"nope\"]\nseeds = 1", "nope");
    refused(
        "name = \"a b\"\nscenes = [\"push_small\"]\nseeds = 1",
        "name `a b`",
    );
    refused(
        "name = \"t\"\nscenes = [\"push_small\"]\nseeds = [1, 1]",
        "1 is listed twice",
    );
    refused(
        "name = \"t\"\nscenes = [\"push_small\"]\nseeds = 0",
        "seeds = 0",
    );
    refused(
        &format!("{head}[grid]\n\"selection.alpha\" = [0.5]"),
        "`selection` is not a section of the params file",
    );
    refused(
        &format!("{head}[grid]\n\"roi.paddin_px\" = [5]"),
        "unknown field `paddin_px`",
    );
    refused(
        &format!("{head}[grid]\n\"roi.padding_px\" = [\"wide\"]"),
        "roi.padding_px",
    );
    refused(
        &format!("{head}[grid]\n\"roi.padding_px\" = [-1]"),
        "roi.padding_px=-1",
    );
    refused(
        &format!("{head}[grid]\n\"roi.padding_px\" = []"),
        "no value",
    );
    refused(
        &format!("{head}[grid]\n\"roi.padding_px\" = 5"),
        "a list of values",
    );
    refused(
        &format!("{head}[grid]\n\"scene.protocol.alpha\" = [-1.0]"),
        "alpha",
    );
    refused(
        &format!("{head}[grid]\n\"scene.no_such.x\" = [1]"),
        "not a field of the scene",
    );
    refused(
        &format!("{head}[grid]\npadding = [1]"),
        "an override path is",
    );
    refused(
        &format!("{head}[grid]\n\"roi.padding_px\" = [5]\n[[cases]]\n\"roi.padding_px\" = 6"),
        "both a grid axis and set in a case",
    );
    // A case equal to the defaults beside the defaults: the same run twice.
    refused(
        &format!("{head}[[cases]]\n\"roi.padding_px\" = 10\n[[cases]]\n\"roi.min_area_px\" = 200"),
        "two cells are the same run",
    );
    // Too many cells is refused before anything is expanded (no memory runs away).
    let values: Vec<String> = (0..400).map(|i| i.to_string()).collect();
    refused(
        &format!(
            "{head}[grid]\n\"roi.padding_px\" = [{v}]\n\"roi.min_area_px\" = [{v}]",
            v = values.join(",")
        ),
        &format!("more than {MAX_CELLS}"),
    );
    refused(
        &format!("{head}[slurm]\ncpus_per_task = 0"),
        "cpus_per_task",
    );
    refused(
        &format!("{head}[slurm]\npartition = \"a\\nb\""),
        "control character",
    );
    refused(
        &format!("{head}[slurm]\nsbatch_options = [\"account=x\"]"),
        "starts with `-`",
    );
}

#[test]
fn shards_are_parsed_strictly() {
    assert_eq!(
        "1/4".parse::<Shard>().expect("parses"),
        Shard { index: 1, count: 4 }
    );
    for bad in ["4/4", "1", "a/2", "0/0", "-1/3", "1/100000"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad} accepted");
    }
}

proptest! {
    #[test]
    fn shards_partition_the_cells_exactly(cells in 0usize..2000, count in 1usize..200) {
        let mut next = 0;
        let mut sizes = Vec::new();
        for index in 0..count {
            let r = Shard { index, count }.range(cells);
            prop_assert_eq!(r.start, next);
            next = r.end;
            sizes.push(r.len());
        }
        prop_assert_eq!(next, cells);
        let (lo, hi) = (sizes.iter().min().copied().unwrap_or(0), sizes.iter().max().copied().unwrap_or(0));
        prop_assert!(hi - lo <= 1, "sizes {:?}", sizes);
    }
}

#[test]
fn the_sbatch_script_asks_for_what_the_plan_needs() {
    let text = r#"
name = "study"
scenes = ["push_small"]
strategies = ["max", "average"]
seeds = 5
max_iterations = 4
[grid]
"roi.padding_px" = [5, 20]
[slurm]
cpus_per_task = 2
memory_per_run_mb = 1500
partition = "short"
sbatch_options = ["--account=lab"]
"#;
    let p = plan(text).expect("plan");
    let e = p.expand().expect("expands");
    assert_eq!(e.cells.len(), 20);
    let s = slurm::script(
        &p,
        &e,
        Some(3),
        Path::new("/opt/sandservo"),
        Path::new("/shared/sw/plan-0123.json"),
        Path::new("/shared/sw"),
    )
    .expect("script");
    assert_eq!(s.shards, 3);
    // The largest shard has 7 cells, 2 at a time: 4 rounds of (1 + 0.5 x 4) min, + 5 min.
    assert_eq!(s.minutes_per_task, 4 * 3 + 5);
    assert_eq!(s.memory_mb, 3000);
    for line in [
        "#SBATCH --array=0-2\n",
        "#SBATCH --cpus-per-task=2\n",
        "#SBATCH --mem=3000M\n",
        "#SBATCH --time=0:17:00\n",
        "#SBATCH --output=/shared/sw/logs/%A_%a.out\n",
        "#SBATCH --partition=short\n",
        "#SBATCH --account=lab\n",
        "#SBATCH --job-name=sandservo-study\n",
        "shards=3\n",
        "exec '/opt/sandservo' sweep '/shared/sw/plan-0123.json' --out '/shared/sw' --shard \"$task/$shards\" --jobs \"${SLURM_CPUS_PER_TASK:-1}\"\n",
    ] {
        assert!(s.text.contains(line), "{line:?} not in:\n{}", s.text);
    }
    assert!(s.text.starts_with("#!/bin/bash\n"));
    assert!(s.text.contains("SLURM_ARRAY_TASK_ID"));
    let script = |shards: Option<usize>, binary: &str, out: &str| {
        slurm::script(
            &p,
            &e,
            shards,
            Path::new(binary),
            Path::new("/o/plan.json"),
            Path::new(out),
        )
    };
    // More shards than cells: one cell each.
    assert_eq!(script(Some(50), "/b", "/o").expect("script").shards, 20);
    // Default: one task per 8 cells.
    assert_eq!(script(None, "/b", "/o").expect("script").shards, 3);
    assert!(script(Some(2), "rel", "/o").is_err());
    assert!(script(Some(2), "/b", "/o'; rm -rf /").is_err());
    // #SBATCH lines are not shell: a folder with a space or a `%` is refused.
    assert!(script(Some(2), "/b", "/my sweeps").is_err());
    assert!(script(Some(2), "/b", "/o%j").is_err());

    // A scene setting's budget sizes the time; setup lines come before the run; the default
    // array stays within Slurm's default MaxArraySize.
    let p = plan(
        r#"
name = "big"
scenes = ["push_small"]
strategies = ["max"]
seeds = 10000
[grid]
"scene.protocol.max_iterations" = [2, 40]
[slurm]
setup = ["module load opencv", "export X=1"]
"#,
    )
    .expect("plan");
    let e = p.expand().expect("expands");
    let s = slurm::script(
        &p,
        &e,
        Some(20000 / 2),
        Path::new("/b"),
        Path::new("/o/p.json"),
        Path::new("/o"),
    )
    .expect("script");
    // Shards of 2 cells, one core: 2 runs of 1 + 0.5 x 40 min, + 5.
    assert_eq!(s.minutes_per_task, 2 * 21 + 5);
    assert!(
        s.text
            .contains("set -euo pipefail\nmodule load opencv\nexport X=1\n")
    );
    let default = slurm::script(
        &p,
        &e,
        None,
        Path::new("/b"),
        Path::new("/o/p.json"),
        Path::new("/o"),
    )
    .expect("script");
    assert_eq!(default.shards, slurm::DEFAULT_MAX_SHARDS);
}

#[test]
fn every_shipped_plan_loads_and_expands() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("sweeps/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).expect("plan text");
            let p = Plan::from_toml(&text, &dir).unwrap_or_else(|e| panic!("{path:?}: {e:#}"));
            assert!(!ids(&p).is_empty(), "{path:?}: no cells");
            names.push(path);
        }
    }
    assert!(names.len() >= 4, "{names:?}");
}
