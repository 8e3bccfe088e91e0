//! `sandservo vision IMAGE [--desired IMAGE] --json`: the controller's view of one image, and of
//! one iteration when a desired image is given.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sandservo::controller::vision::{Contour, Frame, Roi, ToolDetection, Vision, Workspace};
use serde::Serialize;

const AFTER_HELP: &str = "\
Runs the controller's vision on the current image I_k: tool detection, sand fraction and the
sampled contour x^P. With --desired I*, also one iteration's features: the ROI, the clipped ROI,
x^P* and the near contour, the tap cell and the image error e_k.

JSON output (--json): one object, keys always present (null when not computed):
  image                path of IMAGE
  desired              path of --desired, or null
  width_px, height_px  image size
  seed                 seed of the random choices (clipped ROI, tap tie-break)
  normalization        MI normalisation of `error` (desired | arithmetic | geometric | joint)
  tool_centroid_px     [u, v] centroid of the largest blue blob, or null
  tool_area_px         its area in px, or null
  tool_not_visible     why the tool was not found, or null
  sand_fraction        fraction of the image that is sand, 0..1
  roi_px               [u, v, w, h] ROI where IMAGE and --desired differ most (padded), or null
  clipped_roi_px       [u, v, w, h] clipped ROI (height mu(dv)) chosen at random, or null
  contour_px           [[u, v], ...] x^P: N samples of the sand/floor boundary, sorted by v, in
                       clipped_roi_px, or in the whole image (workspace) when that is null
  desired_contour_px   x^P* in clipped_roi_px, paired with contour_px sample by sample, or null
  near_contour_px      x^P⋆ (near contour, eq. 12), paired with contour_px, or null
  contour_distance_px  d(x^P_k, x^P*) after pairing, px, or null
  tap_cell_px          [u, v] centre of the tap cell (largest |I~_k - I~*|), or null
  error                e_k = 1 - NMI(IMAGE, --desired), 0..1, or null
  warnings             list of strings: what could not be computed and why
All coordinates are image pixels: u to the right, v down, origin at the top-left pixel.";

/// Arguments of `sandservo vision`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Current image `I_k` (PNG, RGB).
    pub image: PathBuf,
    /// Desired image `I*` (PNG, RGB, same size).
    #[arg(long)]
    pub desired: Option<PathBuf>,
    /// Print one JSON object (keys below) instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Seed of the random choices (clipped ROI, tap tie-break).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Controller parameters as JSON (any subset of `sandservo_controller::Params`).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Workspace polygon as a flat list `u1,v1,u2,v2,...` (px); default: the whole image.
    #[arg(
        long,
        value_name = "U,V,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub workspace_px: Vec<f64>,
}

/// The `--json` output. Field order is the key order.
#[derive(Debug, Serialize)]
struct Report {
    image: PathBuf,
    desired: Option<PathBuf>,
    width_px: u32,
    height_px: u32,
    seed: u64,
    normalization: sandservo::controller::params::Normalization,
    tool_centroid_px: Option<[f64; 2]>,
    tool_area_px: Option<u32>,
    tool_not_visible: Option<String>,
    sand_fraction: f64,
    roi_px: Option<[u32; 4]>,
    clipped_roi_px: Option<[u32; 4]>,
    contour_px: Vec<[f64; 2]>,
    desired_contour_px: Option<Vec<[f64; 2]>>,
    near_contour_px: Option<Vec<[f64; 2]>>,
    contour_distance_px: Option<f64>,
    tap_cell_px: Option<[f64; 2]>,
    error: Option<f64>,
    warnings: Vec<String>,
}

/// Reads an image as RGB; one without colour (grey, grey + alpha) is read with R = G = B, and
/// said so in `warnings`: the sand mask is an HSV segmentation, which a grey image defeats.
fn load(path: &Path, warnings: &mut Vec<String>) -> Result<image::RgbImage> {
    let image = image::open(path).with_context(|| format!("reading image {}", path.display()))?;
    if !image.color().has_color() {
        warnings.push(format!(
            "{}: a {:?} image without colour, read as RGB with R = G = B: the sand mask (an HSV \
             segmentation of the camera's colour) is unreliable on it",
            path.display(),
            image.color()
        ));
    }
    Ok(image.to_rgb8())
}

fn workspace(flat: &[f64]) -> Result<Workspace> {
    anyhow::ensure!(
        flat.len().is_multiple_of(2),
        "--workspace-px needs pairs u,v (got {} numbers)",
        flat.len()
    );
    let vertices = flat.chunks(2).map(|c| [c[0], c[1]]).collect();
    Workspace::polygon(vertices).context("--workspace-px")
}

fn whole_image_contour(vision: &Vision, frame: &Frame, warnings: &mut Vec<String>) -> Contour {
    let roi = Roi::whole(frame.width_px(), frame.height_px());
    vision.push_feature(frame, roi).unwrap_or_else(|e| {
        warnings.push(format!("contour: {e}"));
        Contour::default()
    })
}

/// Runs the vision pipeline and prints the result.
pub fn run(args: &Args) -> Result<()> {
    let vision = Vision::new(
        super::read_params(args.params.as_deref())?,
        workspace(&args.workspace_px)?,
    )
    .context("controller parameters")?;
    let mut warnings = Vec::new();
    let current = vision
        .frame(&load(&args.image, &mut warnings)?)
        .with_context(|| format!("vision on {}", args.image.display()))?;
    let (tool_centroid_px, tool_area_px, tool_not_visible) = match current.tool() {
        ToolDetection::Visible(b) => (Some(b.centroid_px), Some(b.area_px), None),
        ToolDetection::NotVisible(why) => (None, None, Some(why.to_string())),
    };
    let mut report = Report {
        image: args.image.clone(),
        desired: args.desired.clone(),
        width_px: current.width_px(),
        height_px: current.height_px(),
        seed: args.seed,
        normalization: vision.params().error.normalization,
        tool_centroid_px,
        tool_area_px,
        tool_not_visible,
        sand_fraction: current.sand_fraction(),
        roi_px: None,
        clipped_roi_px: None,
        contour_px: Vec::new(),
        desired_contour_px: None,
        near_contour_px: None,
        contour_distance_px: None,
        tap_cell_px: None,
        error: None,
        warnings: Vec::new(),
    };
    if let Some(path) = &args.desired {
        let desired = vision
            .frame(&load(path, &mut warnings)?)
            .with_context(|| format!("vision on {}", path.display()))?;
        let what = || format!("{} vs {}", args.image.display(), path.display());
        report.error = Some(vision.image_error(&current, &desired).with_context(what)?);
        let mut rng = sandservo::controller::seeded_rng(args.seed);
        report.roi_px = vision
            .identify_roi(&current, &desired)
            .with_context(what)?
            .map(|r| r.to_array());
        match vision.push_features(&current, &desired, &mut rng) {
            Ok(Some(pf)) => {
                report.clipped_roi_px = Some(pf.clipped_roi.to_array());
                report.contour_px = pf.current.points_px;
                report.desired_contour_px = Some(pf.near.desired_matched_px.points_px);
                report.near_contour_px = Some(pf.near.near_px.points_px);
                report.contour_distance_px = Some(pf.near.distance_px);
            }
            Ok(None) => warnings.push("push features: no changed region between the images".into()),
            Err(e) => warnings.push(format!("push features: {e}")),
        }
        match vision.tap_target(&current, &desired, &mut rng) {
            Ok(t) => report.tap_cell_px = Some(t.at_px),
            Err(e) => warnings.push(format!("tap target: {e}")),
        }
    }
    if report.clipped_roi_px.is_none() {
        report.contour_px = whole_image_contour(&vision, &current, &mut warnings).points_px;
    }
    report.warnings = warnings;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report);
    }
    Ok(())
}

fn print_summary(r: &Report) {
    let opt = |x: Option<String>| x.unwrap_or_else(|| "-".into());
    println!(
        "image          {} ({} x {} px)",
        r.image.display(),
        r.width_px,
        r.height_px
    );
    match (&r.tool_centroid_px, &r.tool_not_visible) {
        (Some(c), _) => println!("tool           ({:.1}, {:.1}) px", c[0], c[1]),
        (None, why) => println!("tool           not visible: {}", opt(why.clone())),
    }
    println!("sand fraction  {:.3}", r.sand_fraction);
    println!("contour        {:?}", r.contour_px);
    if let Some(d) = &r.desired {
        println!("desired        {}", d.display());
        println!("error e_k      {}", opt(r.error.map(|e| format!("{e:.4}"))));
        println!("roi            {}", opt(r.roi_px.map(|x| format!("{x:?}"))));
        println!(
            "clipped roi    {}",
            opt(r.clipped_roi_px.map(|x| format!("{x:?}")))
        );
        println!(
            "near contour   {}",
            opt(r.near_contour_px.as_ref().map(|x| format!("{x:?}")))
        );
        println!(
            "d              {}",
            opt(r.contour_distance_px.map(|x| format!("{x:.1} px")))
        );
        println!(
            "tap cell       {}",
            opt(r.tap_cell_px.map(|x| format!("{x:?}")))
        );
    }
    for w in &r.warnings {
        println!("warning        {w}");
    }
}
