//! `sandservo realism`: how close the simulated camera is to the real one, in numbers and in
//! one picture.

use anyhow::{Context, Result, bail};
use sandservo::controller::metrics::{AUTOCORRELATION_LAGS_PX, LookStatistics};
use sandservo::realism::{self, LookContract};
use sandservo::scenes::real_data;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
Renders each scene as the real camera would see it (tool at home, RealSense noise and blur):
its settled initial state in two frames, its desired state I*, and I* again with the sand
built from the second seed. Prints, for these and for every real image in
$SANDSERVO_REAL_DATA/images:

- the look statistics (inside the sand, OpenCV HSV: S < 70, V > 110, opened 5x5, eroded
  21x21): V autocorrelation at lags 2/4/8/16 px, high-pass std (V minus its 9x9 box mean), V
  std and median; contour roughness (perimeter / perimeter after a sigma-15 px blur); floor
  noise (Gaussian-equivalent, grey DN); '!' marks a rendered value outside the real range;
- the image error e = 1 - NMI between: two frames of the same state (noise only), the initial
  and the desired state, the desired state from two seeds, the desired state and its replay
  (the same script on the same packing with every action shifted 0.3 mm: the same shape made
  by other grain motions, the lowest e a loop that shapes perfectly could reach); and between
  every pair of real images.

--replay-path also replays each scene's script action by action on the first seed's packing
(shifted 0.3 mm) and prints e and the ground-truth IoU with the desired state after each
action: the path of an ideal shaper, against which a loop's (IoU_k, e_k) can be read.

--figure writes the real image (--figure-real, default ref.png) beside the first scene's
desired image, both as the controller sees them. It contains the real image: keep it out of
the repository. --sim-figure writes the first scene's initial and desired images side by side.";

/// Arguments of `sandservo realism`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Scenes to render (built-in names or TOML files), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "push_c")]
    pub scenes: Vec<String>,
    /// The two seeds (sand packing and camera noise), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [1u64, 2])]
    pub seeds: Vec<u64>,
    /// Write the side-by-side picture (real | rendered) to this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub figure: Option<PathBuf>,
    /// Write the first scene's initial and desired images side by side to this PNG (rendered
    /// only: free to commit).
    #[arg(long, value_name = "FILE.png")]
    pub sim_figure: Option<PathBuf>,
    /// The real image of the picture (file name in the real data's `images/`).
    #[arg(long, default_value = "ref.png")]
    pub figure_real: String,
    /// Also write every figure as JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    pub json: Option<PathBuf>,
    /// Also replay each scene's script action by action (the ideal shaper's path) and print
    /// e and the ground-truth IoU after each action.
    #[arg(long)]
    pub replay_path: bool,
}

fn row(name: &str, s: &LookStatistics, flags: &[String]) -> String {
    let ac = s
        .autocorrelation
        .iter()
        .map(|a| format!("{a:.2}"))
        .collect::<Vec<_>>()
        .join(" ");
    let mark = if flags.is_empty() { "" } else { " !" };
    format!(
        "| {name} | {ac} | {:.2} | {:.2} | {:.0} | {:.3} | {:.2} |{mark}",
        s.highpass_std_dn, s.v_std_dn, s.v_median_dn, s.contour_roughness, s.floor_noise_dn
    )
}

/// Runs the comparison.
pub fn run(args: &Args) -> Result<()> {
    let [seed, other_seed] = args.seeds[..] else {
        bail!(
            "--seeds takes exactly two seeds, comma-separated (e.g. 1,2); got {:?}",
            args.seeds
        );
    };
    let contract = LookContract::default();
    let real_dir = real_data::dir().with_context(|| {
        format!(
            "real data not found (set {} to the folder holding images/)",
            real_data::ENV_DIR
        )
    })?;
    let real = realism::real_images(&real_dir)?;
    let mut json = serde_json::Map::new();

    println!(
        "| image | V autocorrelation at lags {AUTOCORRELATION_LAGS_PX:?} px | high-pass std (DN) | V std (DN) | V median | contour roughness | floor noise (DN) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut real_json = serde_json::Map::new();
    for r in &real {
        let s = realism::look(&r.name, &r.rgb)?;
        println!("{}", row(&format!("real {}", r.name), &s, &[]));
        real_json.insert(r.name.clone(), serde_json::to_value(s)?);
    }
    json.insert("real_look".into(), real_json.into());

    let mut renders = Vec::new();
    let mut scene_json = serde_json::Map::new();
    for name in &args.scenes {
        let scene = sandservo::beds::load(name).with_context(|| format!("scene {name}"))?;
        eprintln!(
            "realism: rendering {} (seeds {seed}, {other_seed}) ...",
            scene.name
        );
        let r = realism::render_scene(&scene, seed, other_seed)?;
        let mut looks = serde_json::Map::new();
        for (what, img) in [
            ("initial", &r.initial),
            ("desired", &r.desired),
            ("desired, other seed", &r.desired_other_seed),
        ] {
            let s = realism::look(&format!("{} {what}", scene.name), img)?;
            let flags = contract.violations(&s);
            println!("{}", row(&format!("sim {} {what}", scene.name), &s, &flags));
            for f in &flags {
                eprintln!("realism: {} {what}: {f}", scene.name);
            }
            looks.insert(what.into(), serde_json::to_value(s)?);
        }
        let e = r.error_scale()?;
        scene_json.insert(
            scene.name.clone(),
            serde_json::json!({ "look": looks, "error": e }),
        );
        renders.push(r);
    }
    json.insert("scenes".into(), scene_json.into());

    println!();
    println!(
        "| scene | e, same state, two frames (noise only) | e, initial vs desired | e, desired from seeds {seed} and {other_seed} | e, desired vs its replay (script shifted {:.1} mm) | IoU, desired vs replay |",
        realism::REPLAY_SHIFT_M * 1e3
    );
    println!("|---|---|---|---|---|---|");
    for r in &renders {
        let e = r.error_scale()?;
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.3}"));
        println!(
            "| {} | {:.3} | {:.3} | {:.3} | {} | {} |",
            r.scene,
            e.noise_only,
            e.initial_vs_desired,
            e.desired_two_seeds,
            opt(e.desired_replayed),
            opt(r.desired_replayed_iou)
        );
    }
    if args.replay_path {
        let mut paths = serde_json::Map::new();
        for name in &args.scenes {
            let scene = sandservo::beds::load(name).with_context(|| format!("scene `{name}`"))?;
            eprintln!("realism: replaying {} action by action ...", scene.name);
            let steps = realism::replay_path(&scene, seed)?;
            println!();
            println!(
                "{}: the script replayed action by action (seed {seed}): actions, e, IoU, \
                 height RMS error (mm; 2 mm cells, then at the 10 mm shape scale)",
                scene.name
            );
            for s in &steps {
                println!(
                    "| {} | {:.3} | {:.3} | {:.2} | {:.2} |",
                    s.actions, s.error, s.iou, s.height_rms_mm, s.shape_rms_mm
                );
            }
            paths.insert(scene.name.clone(), serde_json::to_value(&steps)?);
        }
        json.insert("replay_path".into(), paths.into());
    }

    println!();
    println!("| real pair (current, desired) | e |");
    println!("|---|---|");
    let pairs = realism::real_pair_errors(&real)?;
    for (a, b, e) in &pairs {
        println!("| {a}, {b} | {e:.3} |");
    }
    json.insert(
        "real_pairs".into(),
        serde_json::to_value(
            pairs
                .iter()
                .map(|(a, b, e)| serde_json::json!({ "current": a, "desired": b, "error": e }))
                .collect::<Vec<_>>(),
        )?,
    );

    if let (Some(path), Some(first)) = (&args.figure, renders.first()) {
        let real_img = real
            .iter()
            .find(|r| r.name == args.figure_real)
            .with_context(|| {
                format!(
                    "no real image {} in {}",
                    args.figure_real,
                    real_dir.display()
                )
            })?;
        let picture = realism::side_by_side(&real_img.rgb, &first.desired)?;
        picture
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!(
            "realism: wrote {} (real {} | sim {} desired)",
            path.display(),
            real_img.name,
            first.scene
        );
    }
    if let (Some(path), Some(first)) = (&args.sim_figure, renders.first()) {
        realism::side_by_side(&first.initial, &first.desired)?
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!(
            "realism: wrote {} (sim {} initial | desired)",
            path.display(),
            first.scene
        );
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
