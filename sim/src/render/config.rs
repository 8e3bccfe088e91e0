//! What the renderer can be asked for: which adapter, how things look, camera effects.
//!
//! Colours are in the camera's output space (what the 8-bit RGB image holds, divided by 255):
//! the defaults were calibrated on the real RealSense images in `shared/real/images` (OpenCV
//! HSV medians: sand S 6-8 / V 165-185, floor H 99 / S 145 / V 52, tool tip H 100 / S 255 /
//! V 190-213), so a lit, flat, unoccluded surface shows its colour unchanged.

use super::error::{RenderError, invalid_config};

/// Environment variable forcing the CPU fallback adapter (`1`): Mesa's lavapipe under Vulkan.
pub const ENV_FORCE_FALLBACK: &str = "SANDSERVO_WGPU_FALLBACK";
/// Environment variable that turns a missing adapter into a test failure (`1`, set by CI).
pub const ENV_REQUIRE_ADAPTER: &str = "SANDSERVO_REQUIRE_GPU_ADAPTER";

/// Which wgpu adapter to render on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdapterChoice {
    /// Whatever wgpu offers first (a GPU when there is one, else a software adapter).
    #[default]
    Any,
    /// Only a CPU "fallback" adapter (lavapipe): bit-stable across machines, slower.
    CpuFallback,
}

impl AdapterChoice {
    /// [`AdapterChoice::CpuFallback`] when `SANDSERVO_WGPU_FALLBACK=1`, else `Any`.
    pub fn from_env() -> AdapterChoice {
        if std::env::var(ENV_FORCE_FALLBACK).is_ok_and(|v| v == "1") {
            AdapterChoice::CpuFallback
        } else {
            AdapterChoice::Any
        }
    }
}

/// Surface colours (camera output space, `0..1` per channel).
#[derive(Debug, Clone, PartialEq)]
pub struct Appearance {
    /// Sand colour of a grain of albedo 1.0, before lighting: chosen so that the rendered
    /// sand's HSV V median (after the luminance field, shading and texture) lies in the real
    /// images' 170-184 (their RGB median is about (174, 175, 170)).
    pub sand_rgb: [f32; 3],
    /// Sandbox floor (real: H 99, S 145, V 52-57). Brighter than that before the luminance
    /// field ([`Lighting::falloff_log`]) darkens the floor's part of the image, right of
    /// the sand, to the real median.
    pub floor_rgb: [f32; 3],
    /// Sandbox walls (the same dark cardboard, a little darker).
    pub wall_rgb: [f32; 3],
    /// The table outside the box.
    pub table_rgb: [f32; 3],
    /// Tool tip (real: H 100, S 255, V ~200 -> RGB (0, 133, 200)).
    pub tip_rgb: [f32; 3],
    /// Tool handle (dark grey).
    pub handle_rgb: [f32; 3],
    /// How far the table lies below the sandbox floor's top face, metres (floor thickness).
    pub table_drop_m: f32,
    /// How strongly a grain's albedo (around 1.0) shows: a grain of albedo `a` is drawn with
    /// `1 + albedo_contrast * (a - 1)`. The world draws albedo in `0.80..1.12` (std 0.09);
    /// the surface smooths it over the grains around, which leaves soft mottling a few
    /// grains wide.
    pub albedo_contrast: f32,
    /// Amplitude of the sub-grain texture each grain carries (relative albedo; the texture is
    /// uniform in `-1..1` per cell). It stands for the real sand's fine grains, far below a
    /// pixel, whose texture shows in the real images' high-pass luminance.
    pub texture_contrast: f32,
    /// Amplitude of loose sand's crumb texture, as a multiple of
    /// [`Appearance::texture_contrast`]: loose kinetic sand is crumbly, its texture far
    /// stronger than that of settled or pressed sand (`ref_tap2.png`: V's high-pass std
    /// 10-13 DN in the loose sand, 3.5 DN in the pressed square). It adds to the sub-grain
    /// texture every grain has.
    pub loose_texture_gain: f32,
    /// Crumb cells across one grain radius (coarser than the sub-grain texture: the real
    /// crumbs are a few millimetres across).
    pub loose_crumb_cells_per_radius: f32,
    /// Darkening of loose sand on the open cracks between its crumbs (one pixel wide, on
    /// the boundaries between neighbouring loose grains), relative albedo before
    /// [`Appearance::albedo_contrast`] scales it: the lines of the real loose sand.
    pub loose_crack_darkening: f32,
    /// Share of the boundaries between neighbouring loose grains that are open cracks.
    pub loose_open_crack_share: f32,
    /// Darkening of loose sand as a whole, relative albedo before
    /// [`Appearance::albedo_contrast`] scales it (0.03 draws it about 0.6 % darker; the
    /// relief of loose sand already shades it more than a pressed patch: `ref_tap2.png`'s
    /// pressed square is 9.8 DN brighter than the loose sand below it).
    pub loose_darkening: f32,
    /// Texture cells across one grain radius (a cell is about two pixels at `push_c`'s camera).
    pub texture_cells_per_radius: f32,
    /// Half-width of each of the two box filters that smooth the sand surface, in drawn
    /// grain radii (at the floor's depth): the surface closes the gaps between grains, and its
    /// edge and relief are smooth at the grain scale (see the renderer's `surface` module).
    pub surface_radius_radii: f32,
    /// Drawn grain radius over the physical one. A coarse-grained packing (grains of a few
    /// mm standing for many real ones) leaves gaps down to the floor that the real, far finer
    /// sand never shows; drawing grains 10 % larger closes most of them. Depth then reads the
    /// sand's top up to 10 % of a radius high (0.3 mm for 3 mm grains).
    pub grain_radius_scale: f32,
}

impl Default for Appearance {
    fn default() -> Self {
        let rgb = |r: f32, g: f32, b: f32| [r / 255.0, g / 255.0, b / 255.0];
        Self {
            sand_rgb: rgb(171.0, 172.0, 166.0),
            floor_rgb: rgb(32.0, 61.6, 74.4),
            wall_rgb: rgb(27.2, 51.5, 62.9),
            table_rgb: rgb(30.0, 30.0, 32.0),
            tip_rgb: rgb(0.0, 133.0, 200.0),
            handle_rgb: rgb(44.0, 50.0, 54.0),
            table_drop_m: 0.004,
            albedo_contrast: 0.2,
            texture_contrast: 0.4,
            loose_texture_gain: 0.5,
            loose_crumb_cells_per_radius: 0.7,
            loose_crack_darkening: 0.5,
            loose_open_crack_share: 0.45,
            loose_darkening: 0.03,
            texture_cells_per_radius: 2.5,
            surface_radius_radii: 2.5,
            grain_radius_scale: 1.1,
        }
    }
}

/// Light and relief: an oblique key light plus ambient light, darkened where the surface is
/// occluded (between grains, in grooves, at the foot of walls and piles).
#[derive(Debug, Clone, PartialEq)]
pub struct Lighting {
    /// Direction the key light comes from, in the world `xy` plane, radians from `+x`
    /// counter-clockwise (default 135 deg: from the image's upper left at camera yaw 0).
    pub key_azimuth_rad: f32,
    /// Elevation of the key light above the horizon, radians.
    pub key_elevation_rad: f32,
    /// Share of ambient light on a flat, unoccluded surface (the key light gives the rest).
    /// 0.75, from the dark tail of the real pushed images' sand (5th percentile of V 126-136
    /// on `ref.png`, `refD2.png`, `ref_C.png`, `ref_exp2.png`): at 0.55 the slopes of pushed
    /// heaps facing away from the key light rendered at 104-115, dark enough to fall out of
    /// the sand mask and pull the measured outline into the sand; at 0.75 the letters' desired
    /// images give 125-135. A flat surface's brightness does not depend on it.
    pub ambient_fraction: f32,
    /// Darkening of the surface where it bridges a gap between grains (its cavity term).
    pub grain_occlusion: f32,
    /// Darkening of grooves, footprints and the foot of piles and walls (occlusion over a few
    /// grain diameters).
    pub relief_occlusion: f32,
    /// Darkening by cast shadows of the key light (heightfield shadows).
    pub shadow_strength: f32,
    /// The large-scale luminance field (light falloff and vignetting together): the image is
    /// multiplied by `exp(c0 x + c1 y + c2 x^2 + c3 x y + c4 y^2)`, with `x = (u - cx) / s`,
    /// `y = (v - cy) / s`, `(cx, cy)` the image centre and `s` half the image width. The
    /// default is the least-squares fit of `ln V` over the sand (HSV S < 70, V > 110, opened
    /// 5x5, eroded 21x21) of the five real images in `shared/real/images`, with one offset
    /// per image: the sand is brightest left of centre and falls off by about 25 % towards
    /// the sandbox's right side and the corners.
    pub falloff_log: [f32; 5],
}

impl Default for Lighting {
    fn default() -> Self {
        Self {
            key_azimuth_rad: 135f32.to_radians(),
            key_elevation_rad: 50f32.to_radians(),
            ambient_fraction: 0.75,
            grain_occlusion: 0.05,
            relief_occlusion: 0.6,
            shadow_strength: 0.55,
            falloff_log: [-0.381, -0.0166, -0.322, 0.0072, -0.087],
        }
    }
}

/// Seeded per-frame camera effects: what the real sensor adds to the scene's light.
///
/// The default is the real camera ([`CameraEffects::realsense`]); [`CameraEffects::none`]
/// turns every effect off, so that the same state renders to the same image (tests).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEffects {
    /// Seed of every random draw; frame `k` of a renderer draws from `(seed, k)`.
    pub seed: u64,
    /// Standard deviation of the optics' blur, pixels (a Gaussian over the pixel and its 4
    /// neighbours; at most 0.7 px, where the corners would take over 2 %); 0: none.
    pub blur_sigma_px: f32,
    /// Standard deviation of additive sensor noise per channel, digital numbers (0..255).
    pub noise_std_dn: f32,
    /// Standard deviation of a per-frame exposure gain, relative (0.05 = 5 %).
    pub exposure_jitter: f32,
    /// Standard deviation of per-frame, per-channel white-balance gains, relative.
    pub white_balance_jitter: f32,
}

impl CameraEffects {
    /// No effect at all: the image is the scene's light, quantised.
    pub fn none() -> CameraEffects {
        CameraEffects {
            seed: 0,
            blur_sigma_px: 0.0,
            noise_std_dn: 0.0,
            exposure_jitter: 0.0,
            white_balance_jitter: 0.0,
        }
    }

    /// The paper's RealSense colour stream, calibrated on the real images in
    /// `shared/real/images`: their floor noise (sqrt(pi/2) x the mean absolute deviation of
    /// horizontal grey differences over the eroded floor, / sqrt 2) is 0.71-0.79 DN, which
    /// per-channel Gaussian noise of 1.1 DN after the blur reproduces (0.67 of it reaches the
    /// grey image; 8-bit rounding adds the rest); a slight blur (sigma 0.5 px) softens edges
    /// as the real lens and demosaicing do. No exposure or white-balance jitter: the real
    /// images' colour statistics agree to a few DN.
    pub fn realsense(seed: u64) -> CameraEffects {
        CameraEffects {
            seed,
            blur_sigma_px: 0.5,
            noise_std_dn: 1.1,
            exposure_jitter: 0.0,
            white_balance_jitter: 0.0,
        }
    }

    /// Whether any effect is on.
    pub fn any(&self) -> bool {
        self.blur_sigma_px > 0.0
            || self.noise_std_dn > 0.0
            || self.exposure_jitter > 0.0
            || self.white_balance_jitter > 0.0
    }

    /// The blur's weights: centre and each of the 4 neighbours (summing to 1 over the 5
    /// taps).
    pub fn blur_weights(&self) -> [f32; 2] {
        if self.blur_sigma_px <= 0.0 {
            return [1.0, 0.0];
        }
        let e = (-1.0 / (2.0 * self.blur_sigma_px * self.blur_sigma_px)).exp();
        let sum = 1.0 + 4.0 * e;
        [1.0 / sum, e / sum]
    }
}

impl Default for CameraEffects {
    fn default() -> Self {
        CameraEffects::realsense(0)
    }
}

/// Everything the renderer is configured with.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderConfig {
    /// Which adapter (default: [`AdapterChoice::from_env`]).
    pub adapter: AdapterChoice,
    /// Surface colours.
    pub appearance: Appearance,
    /// Light and relief.
    pub lighting: Lighting,
    /// Camera effects (the real sensor's by default).
    pub effects: CameraEffects,
    /// Grains deeper than this many radii below the local top of the sand are not drawn (a
    /// coarse grid of top heights decides). Off (`f32::INFINITY`) by default: on settled,
    /// random packings the grid's estimate of the top opens holes even at 3.5 radii (the
    /// camera sees deep through gaps), and it saves little, since the splat visits grains
    /// nearest first and rejects hidden pixels before any square root.
    pub cull_depth_radii: f32,
    /// Re-render only the part of the cached sand layer that the grains which moved can
    /// change (on by default; bit for bit the same image as a whole re-render). During a push
    /// that is a fifth of the frame or less; off, every change re-splats and re-lights all of
    /// it (the benchmark's reference). Burial culling needs the whole pile, so with a finite
    /// [`RenderConfig::cull_depth_radii`] the layer is always re-rendered whole.
    pub incremental_sand: bool,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            adapter: AdapterChoice::from_env(),
            appearance: Appearance::default(),
            lighting: Lighting::default(),
            effects: CameraEffects::default(),
            cull_depth_radii: f32::INFINITY,
            incremental_sand: true,
        }
    }
}

fn unit_rgb(field: &str, rgb: [f32; 3]) -> Result<(), RenderError> {
    if rgb.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
        Ok(())
    } else {
        Err(invalid_config(
            field,
            format!("{rgb:?}: each channel must be in 0..=1"),
        ))
    }
}

fn in_range(field: &str, v: f32, lo: f32, hi: f32) -> Result<(), RenderError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid_config(field, format!("{v} must be in {lo}..={hi}")))
    }
}

impl RenderConfig {
    /// Checks every value against its domain.
    pub fn validate(&self) -> Result<(), RenderError> {
        let a = &self.appearance;
        unit_rgb("appearance.sand_rgb", a.sand_rgb)?;
        unit_rgb("appearance.floor_rgb", a.floor_rgb)?;
        unit_rgb("appearance.wall_rgb", a.wall_rgb)?;
        unit_rgb("appearance.table_rgb", a.table_rgb)?;
        unit_rgb("appearance.tip_rgb", a.tip_rgb)?;
        unit_rgb("appearance.handle_rgb", a.handle_rgb)?;
        in_range("appearance.table_drop_m", a.table_drop_m, 0.0, 1.0)?;
        in_range("appearance.albedo_contrast", a.albedo_contrast, 0.0, 4.0)?;
        in_range("appearance.texture_contrast", a.texture_contrast, 0.0, 1.0)?;
        in_range(
            "appearance.loose_texture_gain",
            a.loose_texture_gain,
            0.0,
            8.0,
        )?;
        in_range(
            "appearance.loose_crumb_cells_per_radius",
            a.loose_crumb_cells_per_radius,
            0.1,
            16.0,
        )?;
        in_range(
            "appearance.loose_crack_darkening",
            a.loose_crack_darkening,
            0.0,
            1.0,
        )?;
        in_range(
            "appearance.loose_open_crack_share",
            a.loose_open_crack_share,
            0.0,
            1.0,
        )?;
        in_range("appearance.loose_darkening", a.loose_darkening, 0.0, 1.0)?;
        in_range(
            "appearance.texture_cells_per_radius",
            a.texture_cells_per_radius,
            0.1,
            16.0,
        )?;
        in_range(
            "appearance.surface_radius_radii",
            a.surface_radius_radii,
            0.0,
            8.0,
        )?;
        in_range(
            "appearance.grain_radius_scale",
            a.grain_radius_scale,
            0.5,
            2.0,
        )?;
        let l = &self.lighting;
        in_range("lighting.key_azimuth_rad", l.key_azimuth_rad, -10.0, 10.0)?;
        in_range(
            "lighting.key_elevation_rad",
            l.key_elevation_rad,
            0.05,
            std::f32::consts::FRAC_PI_2,
        )?;
        in_range("lighting.ambient_fraction", l.ambient_fraction, 0.0, 1.0)?;
        in_range("lighting.grain_occlusion", l.grain_occlusion, 0.0, 1.0)?;
        in_range("lighting.relief_occlusion", l.relief_occlusion, 0.0, 1.0)?;
        in_range("lighting.shadow_strength", l.shadow_strength, 0.0, 1.0)?;
        for (i, c) in l.falloff_log.iter().enumerate() {
            in_range(&format!("lighting.falloff_log[{i}]"), *c, -4.0, 4.0)?;
        }
        let e = &self.effects;
        in_range("effects.noise_std_dn", e.noise_std_dn, 0.0, 64.0)?;
        in_range("effects.blur_sigma_px", e.blur_sigma_px, 0.0, 0.7)?;
        in_range("effects.exposure_jitter", e.exposure_jitter, 0.0, 0.5)?;
        in_range(
            "effects.white_balance_jitter",
            e.white_balance_jitter,
            0.0,
            0.5,
        )?;
        if self.cull_depth_radii.is_nan() || self.cull_depth_radii <= 0.0 {
            return Err(invalid_config(
                "cull_depth_radii",
                format!("{} must be > 0", self.cull_depth_radii),
            ));
        }
        Ok(())
    }
}
