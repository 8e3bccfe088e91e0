//! Validation of scene files at the boundary: every error names the file and the field.

use crate::{InitialSand, RegionM, RobotSpec, Scene, ScriptedAction, Target};
use std::path::{Path, PathBuf};

/// How far inside the image the home pixel must lie, px: the tool tip's image is ~30 x 40 px
/// at the pushing height, so at home (higher, smaller) it is seen whole at 20 px from the edge;
/// a home on the edge leaves the tool undetected and every leg to it times out.
pub const HOME_MARGIN_PX: f64 = 20.0;

/// Smallest grain radius, metres (0.5 mm). The grains are coarse stand-ins for lumps of sand;
/// below this a full-size bed needs tens of millions of them (see the world's grain limit).
pub const MIN_GRAIN_RADIUS_M: f64 = 0.0005;

/// Most points read in one pixel outline of an initial bed (a photograph's sand mask traced
/// at one pixel has a few thousand).
pub const MAX_OUTLINE_POINTS: usize = 100_000;

/// Everything that can be wrong with a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {}: {message}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        message: String,
    },
    /// The TOML is malformed or a field has the wrong type (the message names the key and line).
    #[error("malformed scene file {}: {message}", file.display())]
    Parse {
        /// The file.
        file: PathBuf,
        /// The parser's message, with the offending key and line.
        message: String,
    },
    /// A field has a value outside its domain.
    #[error("invalid scene file {}: field `{field}`: {reason}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Dotted path of the field, e.g. `initial.region.x_m`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// No built-in scene by that name and no such file.
    #[error("no scene named `{name}` (built-in scenes: {known}) and no such file")]
    UnknownScene {
        /// What was asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
}

struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn fail(&self, field: &str, reason: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    fn finite(&self, field: &str, v: f64) -> Result<(), SceneError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be a finite number, got {v}")))
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), SceneError> {
        self.finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be > 0, got {v}")))
        }
    }

    fn in_range(&self, field: &str, v: f64, range: [f64; 2], unit: &str) -> Result<(), SceneError> {
        self.finite(field, v)?;
        if (range[0]..=range[1]).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(
                field,
                format!("{v:.3e} is outside [{}, {}] {unit}", range[0], range[1]),
            ))
        }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<(), SceneError> {
        self.finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be >= 0, got {v}")))
        }
    }

    fn range(&self, field: &str, r: [f64; 2]) -> Result<(), SceneError> {
        self.finite(field, r[0])?;
        self.finite(field, r[1])?;
        if r[0] < r[1] {
            Ok(())
        } else {
            Err(self.fail(
                field,
                format!("must be [min, max] with min < max, got {r:?}"),
            ))
        }
    }

    fn region_inside(
        &self,
        field: &str,
        region: &RegionM,
        half: [f64; 2],
    ) -> Result<(), SceneError> {
        self.range(&format!("{field}.x_m"), region.x_m)?;
        self.range(&format!("{field}.y_m"), region.y_m)?;
        let tol = 1e-9;
        if region.x_m[0] < -half[0] - tol || region.x_m[1] > half[0] + tol {
            return Err(self.fail(
                &format!("{field}.x_m"),
                format!(
                    "{:?} lies outside the sandbox (x in [{}, {}])",
                    region.x_m, -half[0], half[0]
                ),
            ));
        }
        if region.y_m[0] < -half[1] - tol || region.y_m[1] > half[1] + tol {
            return Err(self.fail(
                &format!("{field}.y_m"),
                format!(
                    "{:?} lies outside the sandbox (y in [{}, {}])",
                    region.y_m, -half[1], half[1]
                ),
            ));
        }
        Ok(())
    }

    /// A bed height: positive and at least a grain diameter.
    fn bed_height(&self, field: &str, height_m: f64, radius_m: f64) -> Result<(), SceneError> {
        self.positive(field, height_m)?;
        if height_m < 2.0 * radius_m {
            return Err(self.fail(
                field,
                format!(
                    "{height_m} m is less than one grain diameter ({} m)",
                    2.0 * radius_m
                ),
            ));
        }
        Ok(())
    }

    /// At least `min` finite pixels, each inside the `size_px` image; consecutive points
    /// distinct.
    fn pixels(
        &self,
        field: &str,
        points: &[[f64; 2]],
        min: usize,
        size_px: [u32; 2],
    ) -> Result<(), SceneError> {
        if points.len() < min {
            return Err(self.fail(
                field,
                format!("{} point(s); at least {min} are needed", points.len()),
            ));
        }
        if points.len() > MAX_OUTLINE_POINTS {
            return Err(self.fail(
                field,
                format!(
                    "{} points; at most {MAX_OUTLINE_POINTS} are read",
                    points.len()
                ),
            ));
        }
        let (w, h) = (f64::from(size_px[0]), f64::from(size_px[1]));
        for (i, p) in points.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), p[0])?;
            self.finite(&format!("{field}[{i}]"), p[1])?;
            if p[0] < 0.0 || p[0] > w - 1.0 || p[1] < 0.0 || p[1] > h - 1.0 {
                return Err(self.fail(
                    &format!("{field}[{i}]"),
                    format!("{p:?} lies outside the {w} x {h} px image"),
                ));
            }
        }
        // Points closer than a hundredth of a pixel are one point: no outline through them.
        let same = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 0.01;
        if min >= 2 && points.windows(2).all(|w| same(w[0], w[1])) {
            return Err(self.fail(field, "all points are the same: no outline"));
        }
        Ok(())
    }

    fn point_inside(&self, field: &str, p: [f64; 2], half: [f64; 2]) -> Result<(), SceneError> {
        self.finite(field, p[0])?;
        self.finite(field, p[1])?;
        if p[0].abs() > half[0] || p[1].abs() > half[1] {
            return Err(self.fail(field, format!("{p:?} lies outside the sandbox")));
        }
        Ok(())
    }
}

impl Scene {
    /// Checks every field's domain; `file` names the source in the error.
    pub fn validate(&self, file: &Path) -> Result<(), SceneError> {
        let c = Checker { file };
        if self.name.trim().is_empty() {
            return Err(c.fail("name", "must not be empty"));
        }
        let sb = &self.sandbox;
        c.positive("sandbox.inner_size_m[0]", sb.inner_size_m[0])?;
        c.positive("sandbox.inner_size_m[1]", sb.inner_size_m[1])?;
        c.positive("sandbox.wall_height_m", sb.wall_height_m)?;
        c.positive("sandbox.wall_thickness_m", sb.wall_thickness_m)?;
        let half = [sb.inner_size_m[0] / 2.0, sb.inner_size_m[1] / 2.0];

        let cam = &self.camera;
        if cam.width_px == 0 || cam.height_px == 0 {
            return Err(c.fail("camera.width_px", "image size must be non-zero"));
        }
        c.positive("camera.fx_px", cam.fx_px)?;
        c.positive("camera.fy_px", cam.fy_px)?;
        c.finite("camera.cx_px", cam.cx_px)?;
        c.finite("camera.cy_px", cam.cy_px)?;
        c.finite("camera.yaw_rad", cam.yaw_rad)?;
        c.finite("camera.center_m", cam.center_m[0])?;
        c.finite("camera.center_m", cam.center_m[1])?;
        c.in_range(
            "camera.height_m",
            cam.height_m,
            [0.0, 10.0],
            "m (a camera over a lab sandbox)",
        )?;
        if cam.height_m <= sb.wall_height_m {
            return Err(c.fail(
                "camera.height_m",
                format!(
                    "camera at {:.3} m must be above the walls ({:.3} m)",
                    cam.height_m, sb.wall_height_m
                ),
            ));
        }

        let m = &self.material;
        c.positive("material.grain_radius_m", m.grain_radius_m)?;
        if m.grain_radius_m > 0.02 {
            return Err(c.fail(
                "material.grain_radius_m",
                format!("{} m is not a sand grain (max 0.02 m)", m.grain_radius_m),
            ));
        }
        // Physical ranges: beyond them the model is not sand, and the solver either stalls
        // (a grain of 1e40 kg never moves: the run "shapes" nothing and exits 0) or crawls (a
        // Bond number of 1e6 takes minutes per push).
        c.in_range(
            "material.grain_density_kg_per_m3",
            m.grain_density_kg_per_m3,
            [100.0, 20_000.0],
            "kg/m^3 (foams to tungsten; kinetic sand ~1600)",
        )?;
        c.in_range(
            "material.friction",
            m.friction,
            [0.0, 2.0],
            "(Coulomb coefficient; granular materials 0.2-1)",
        )?;
        c.in_range(
            "material.bond_number",
            m.bond_number,
            [0.0, 100.0],
            "(cohesion over grain weight; kinetic sand here 8)",
        )?;
        c.in_range(
            "material.cohesion_gap_ratio",
            m.cohesion_gap_ratio,
            [0.0, 2.0],
            "(bridge rupture gap over the radius; liquid bridges break within ~r)",
        )?;
        if m.grain_radius_m < MIN_GRAIN_RADIUS_M {
            return Err(c.fail(
                "material.grain_radius_m",
                format!(
                    "{} m is below {MIN_GRAIN_RADIUS_M} m: grains stand for lumps of sand, \
                     and finer ones would need millions per litre",
                    m.grain_radius_m
                ),
            ));
        }

        match &self.initial {
            InitialSand::FlatBed {
                region, height_m, ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.positive("initial.height_m", *height_m)?;
                if *height_m < 2.0 * m.grain_radius_m {
                    return Err(c.fail(
                        "initial.height_m",
                        format!(
                            "{height_m} m is less than one grain diameter ({} m)",
                            2.0 * m.grain_radius_m
                        ),
                    ));
                }
            }
            InitialSand::Piles {
                region,
                base_height_m,
                piles,
                ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.non_negative("initial.base_height_m", *base_height_m)?;
                if piles.is_empty() && *base_height_m <= 0.0 {
                    return Err(c.fail("initial.piles", "no piles and no base layer: no sand"));
                }
                for (i, p) in piles.iter().enumerate() {
                    c.point_inside(&format!("initial.piles[{i}].center_m"), p.center_m, half)?;
                    c.positive(&format!("initial.piles[{i}].radius_m"), p.radius_m)?;
                    c.positive(&format!("initial.piles[{i}].height_m"), p.height_m)?;
                }
            }
            InitialSand::Loose {
                region,
                mean_height_m,
                roughness_m,
                ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.positive("initial.mean_height_m", *mean_height_m)?;
                c.non_negative("initial.roughness_m", *roughness_m)?;
            }
            InitialSand::Contour {
                region,
                height_m,
                contour_px,
                sand_px,
                ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.bed_height("initial.height_m", *height_m, m.grain_radius_m)?;
                c.pixels(
                    "initial.contour_px",
                    contour_px,
                    2,
                    [self.camera.width_px, self.camera.height_px],
                )?;
                c.pixels(
                    "initial.sand_px",
                    std::slice::from_ref(sand_px),
                    1,
                    [self.camera.width_px, self.camera.height_px],
                )?;
            }
            InitialSand::Image {
                region,
                height_m,
                path,
                ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.bed_height("initial.height_m", *height_m, m.grain_radius_m)?;
                if path.as_os_str().is_empty() {
                    return Err(c.fail("initial.path", "must name an image file"));
                }
            }
            InitialSand::Outline {
                region,
                height_m,
                polygons_px,
                ..
            } => {
                c.region_inside("initial.region", region, half)?;
                c.bed_height("initial.height_m", *height_m, m.grain_radius_m)?;
                if polygons_px.is_empty() {
                    return Err(c.fail("initial.polygons_px", "no polygons: no sand"));
                }
                for (i, poly) in polygons_px.iter().enumerate() {
                    c.pixels(
                        &format!("initial.polygons_px[{i}]"),
                        poly,
                        3,
                        [self.camera.width_px, self.camera.height_px],
                    )?;
                }
            }
        }
        let top = self.initial.top_height_m();
        if top > sb.wall_height_m * 1.5 {
            return Err(c.fail(
                "initial",
                format!(
                    "sand up to {top} m is far above the {} m walls",
                    sb.wall_height_m
                ),
            ));
        }

        match &self.target {
            Target::Scripted { actions } => {
                if actions.is_empty() {
                    return Err(c.fail("target.actions", "a scripted target needs actions"));
                }
                for (i, a) in actions.iter().enumerate() {
                    match a {
                        ScriptedAction::Push {
                            from_m,
                            to_m,
                            yaw_rad,
                        } => {
                            c.point_inside(&format!("target.actions[{i}].from_m"), *from_m, half)?;
                            c.point_inside(&format!("target.actions[{i}].to_m"), *to_m, half)?;
                            c.finite(&format!("target.actions[{i}].yaw_rad"), *yaw_rad)?;
                        }
                        ScriptedAction::Tap { at_m, bottom_z_m } => {
                            c.point_inside(&format!("target.actions[{i}].at_m"), *at_m, half)?;
                            if let Some(z) = bottom_z_m {
                                c.non_negative(&format!("target.actions[{i}].bottom_z_m"), *z)?;
                            }
                        }
                    }
                }
            }
            Target::Image { path } => {
                if path.as_os_str().is_empty() {
                    return Err(c.fail("target.path", "must name an image file"));
                }
            }
        }

        let r = &self.robot;
        c.finite("robot.base_yaw_rad", r.base_yaw_rad)?;
        let (w, h) = (f64::from(cam.width_px), f64::from(cam.height_px));
        for (i, v) in r.home_px.iter().enumerate() {
            c.finite("robot.home_px", *v)?;
            let lim = if i == 0 { w } else { h };
            if *v < HOME_MARGIN_PX || *v > lim - HOME_MARGIN_PX {
                return Err(c.fail(
                    "robot.home_px",
                    format!(
                        "{:?} is not at least {HOME_MARGIN_PX} px inside the {w} x {h} image: \
                         the tool must be seen whole at home",
                        r.home_px
                    ),
                ));
            }
        }
        c.positive("robot.travel_height_m", r.travel_height_m)?;
        c.non_negative("robot.push_height_m", r.push_height_m)?;
        c.non_negative("robot.tap_height_m", r.tap_height_m)?;
        if r.travel_height_m <= r.push_height_m || r.travel_height_m <= r.tap_height_m {
            return Err(c.fail(
                "robot.travel_height_m",
                "must be above the push and tap heights",
            ));
        }
        // Above the arm's own saturation a servo loop would be commanded speeds it never
        // reaches (a waypoint overshot or never reached, found only after the set-up).
        for (field, v, max, unit) in [
            (
                "robot.speed_xy_m_per_s",
                r.speed_xy_m_per_s,
                RobotSpec::MAX_SPEED_M_PER_S,
                "m/s",
            ),
            (
                "robot.speed_z_m_per_s",
                r.speed_z_m_per_s,
                RobotSpec::MAX_SPEED_M_PER_S,
                "m/s",
            ),
            (
                "robot.yaw_rate_rad_per_s",
                r.yaw_rate_rad_per_s,
                RobotSpec::MAX_YAW_RATE_RAD_PER_S,
                "rad/s",
            ),
        ] {
            c.positive(field, v)?;
            if v > max {
                return Err(c.fail(
                    field,
                    format!("{v} {unit} is above the arm's limit of {max} {unit}"),
                ));
            }
        }

        if !self.workspace_px.is_empty() && self.workspace_px.len() < 3 {
            return Err(c.fail(
                "workspace_px",
                format!(
                    "a polygon needs at least 3 vertices, got {}",
                    self.workspace_px.len()
                ),
            ));
        }
        for (i, p) in self.workspace_px.iter().enumerate() {
            c.finite(&format!("workspace_px[{i}]"), p[0])?;
            c.finite(&format!("workspace_px[{i}]"), p[1])?;
        }

        let p = &self.protocol;
        if p.schedule.is_empty() {
            return Err(c.fail("protocol.schedule", "must list at least one action type"));
        }
        c.positive("protocol.alpha", p.alpha)?;
        c.non_negative("protocol.target_error", p.target_error)?;
        if p.max_iterations == 0 {
            return Err(c.fail("protocol.max_iterations", "must be at least 1"));
        }
        Ok(())
    }
}
