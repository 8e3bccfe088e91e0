//! `sandservo render SCENE --out FILE.png`: look at a scene before running it.

use anyhow::{Context, Result, bail};
use sandservo::scenes::Target;
use sandservo::sim::camera::Camera;
use sandservo::sim::render::{CameraEffects, DepthImage, RenderConfig, Renderer};
use sandservo::sim::scenario::{DESIRED_FRAME_INDEX, apply_scripted_target};
use sandservo::sim::world::home_position_m;
use sandservo::sim::{SandWorld, SimConfig};
use std::io::Write;
use std::path::{Path, PathBuf};

const AFTER_HELP: &str = "\
Builds the scene's sand, lets it settle, parks the tool above the home pixel and renders what
the top-down camera sees (640 x 480 RGB by default). With --desired, renders the desired image
I* instead: the scripted target actions applied to the same settled state, photographed with
the tool at home (an image target is copied as it is).

--depth writes the z-depth of every pixel along the optical axis, in metres (the floor reads
the camera height): .tiff (32-bit float grayscale) or .npy (little-endian float32, rows of v).

The adapter is any wgpu adapter; SANDSERVO_WGPU_FALLBACK=1 forces the CPU one (lavapipe).";

/// Arguments of `sandservo render`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Built-in scene name or path to a scene TOML file.
    pub scene: String,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the depth image (metres): FILE.tiff or FILE.npy.
    #[arg(long, value_name = "FILE")]
    pub depth: Option<PathBuf>,
    /// Seed of the initial sand (overrides the scene's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Render the desired image I* instead of the initial state.
    #[arg(long)]
    pub desired: bool,
}

/// Renders the scene.
pub fn run(args: &Args) -> Result<()> {
    let depth_format = args.depth.as_deref().map(DepthFormat::of).transpose()?;
    // Checked before the sand is built: the image is written as PNG only (lossless; the
    // controller's error and vision read exact pixels).
    let png = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        bail!(
            "--out {}: the image is written as PNG; name it FILE.png",
            args.out.display()
        );
    }
    let mut scene =
        sandservo::beds::load(&args.scene).with_context(|| format!("scene {}", args.scene))?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    let camera = Camera::from_spec(&scene.camera)
        .with_context(|| format!("scene {}: camera", scene.name))?;
    let render_config = RenderConfig {
        effects: CameraEffects::realsense(scene.seed),
        ..RenderConfig::default()
    };
    let mut renderer = Renderer::new(&camera, render_config).context("opening the renderer")?;
    eprintln!("render: {} on {}", scene.name, renderer.adapter());

    let (rgb, depth) = if let (true, Target::Image { path }) = (args.desired, &scene.target) {
        if args.depth.is_some() {
            bail!(
                "scene {}: the desired image is a file ({}): it has no depth",
                scene.name,
                path.display()
            );
        }
        let img = image::open(path).with_context(|| format!("desired image {}", path.display()))?;
        (img.to_rgb8(), None)
    } else {
        let mut world = SandWorld::with_config(&scene, SimConfig::default())
            .with_context(|| format!("scene {}: building and settling the sand", scene.name))?;
        // Each photograph its own sensor noise, the one the run's would have: `I*` the
        // desired image's draw, the initial state the first frame's (`I_1`), tool at home.
        if args.desired {
            apply_scripted_target(&mut world, &scene)
                .with_context(|| format!("scene {}: making the desired shape", scene.name))?;
            renderer.set_frame_index(DESIRED_FRAME_INDEX);
        } else {
            world
                .place_tool(home_position_m(&scene)?, 0.0)
                .with_context(|| format!("scene {}: parking the tool at home", scene.name))?;
            renderer.set_frame_index(0);
        }
        let frame = renderer.render(&world.view()).context("rendering")?;
        (frame.rgb, Some(frame.depth_m))
    };

    rgb.save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("render: wrote {}", args.out.display());
    if let (Some(path), Some(format), Some(depth)) = (&args.depth, depth_format, depth) {
        format
            .write(path, &depth)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("render: wrote {}", path.display());
    }
    Ok(())
}

/// How the depth image is written, from the file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DepthFormat {
    /// 32-bit float grayscale TIFF.
    Tiff,
    /// NumPy `.npy`, little-endian float32, shape (height, width).
    Npy,
}

impl DepthFormat {
    fn of(path: &Path) -> Result<DepthFormat> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("tif" | "tiff") => Ok(DepthFormat::Tiff),
            Some("npy") => Ok(DepthFormat::Npy),
            _ => bail!(
                "--depth {}: the file must end in .tiff or .npy",
                path.display()
            ),
        }
    }

    fn write(self, path: &Path, depth: &DepthImage) -> Result<()> {
        let file = std::fs::File::create(path)?;
        let mut out = std::io::BufWriter::new(file);
        let (w, h) = depth.dimensions();
        match self {
            DepthFormat::Tiff => {
                let mut encoder = tiff::encoder::TiffEncoder::new(&mut out)?;
                encoder.write_image::<tiff::encoder::colortype::Gray32Float>(
                    w,
                    h,
                    depth.as_raw(),
                )?;
            }
            DepthFormat::Npy => {
                out.write_all(&npy_header(h, w))?;
                for v in depth.as_raw() {
                    out.write_all(&v.to_le_bytes())?;
                }
            }
        }
        out.flush()?;
        Ok(())
    }
}

/// An NPY 1.0 header for a C-order float32 array of shape `(rows, cols)`: magic, version,
/// header length, then the dict padded with spaces so the data starts on a multiple of 64.
fn npy_header(rows: u32, cols: u32) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    let unpadded = 10 + dict.len() + 1;
    let total = unpadded.div_ceil(64) * 64;
    let mut header = Vec::with_capacity(total);
    header.extend_from_slice(b"\x93NUMPY\x01\x00");
    header.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    header.extend_from_slice(dict.as_bytes());
    header.resize(total - 1, b' ');
    header.push(b'\n');
    header
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_names_the_shape() {
        let h = npy_header(480, 640);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(usize::from(u16::from_le_bytes([h[8], h[9]])), h.len() - 10);
        let dict = String::from_utf8_lossy(&h[10..]);
        assert!(
            dict.contains("'shape': (480, 640)") && dict.ends_with('\n'),
            "{dict}"
        );
    }

    #[test]
    fn depth_format_follows_the_extension() {
        assert_eq!(
            DepthFormat::of(Path::new("a/d.tiff")).ok(),
            Some(DepthFormat::Tiff)
        );
        assert_eq!(
            DepthFormat::of(Path::new("d.TIF")).ok(),
            Some(DepthFormat::Tiff)
        );
        assert_eq!(
            DepthFormat::of(Path::new("d.npy")).ok(),
            Some(DepthFormat::Npy)
        );
        assert!(DepthFormat::of(Path::new("d.png")).is_err());
    }
}
