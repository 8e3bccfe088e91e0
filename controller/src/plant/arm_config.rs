//! The real arm and its camera as data (`arm.toml`): which plant, its ROS names, its
//! calibration (home pixel, workspace mask, tool footprint, image-to-robot axes) and its safety
//! limits. Parsed and checked on every build; driving the arm needs the `kinova` feature, and
//! a build without it refuses a file that names the arm with [`PlantError::NotBuilt`].
//!
//! ```toml
//! plant = "kinova"
//! robot_name = "m1n6s200"          # kinova-ros robot type: the paper's 6-DOF Mico
//! camera_yaw_rad = 0.0             # with robot.base_yaw_rad: the image-to-robot axes
//! workspace_px = [[40, 20], [600, 20], [600, 460], [40, 460]]
//! tool_footprint_px = [30, 40]
//!
//! [ros]
//! camera_topic = "/camera/color/image_raw"
//!
//! [robot]                          # sandservo_scenes::RobotSpec: home pixel, heights, speeds
//! home_px = [493, 280]
//!
//! [safety]                         # safety::SafetyLimits
//! box_min_m = [-0.30, -0.65, 0.0]
//! box_max_m = [0.30, -0.20, 0.25]
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::PlantError;
use super::safety::SafetyLimits;
use crate::params::Params;

/// Most bytes an arm file may have (it is a few hundred).
pub const MAX_ARM_FILE_BYTES: u64 = 64 * 1024;

/// The real plants an arm file can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmKind {
    /// A Kinova arm through the official kinova-ros driver (ROS1), feature `kinova`.
    Kinova,
}

impl ArmKind {
    /// The cargo feature that drives this plant.
    pub fn feature(self) -> &'static str {
        match self {
            ArmKind::Kinova => "kinova",
        }
    }

    /// Whether this build has that feature.
    pub fn is_built(self) -> bool {
        match self {
            ArmKind::Kinova => cfg!(feature = "kinova"),
        }
    }
}

/// Where the ROS graph is and what the camera publishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosConfig {
    /// The ROS master, `ROS_MASTER_URI`.
    pub master_uri: String,
    /// The camera's `sensor_msgs/Image` topic (bgr8 or rgb8). realsense-ros publishes
    /// `/camera/color/image_raw`; the paper's original code read `/camera/rgb/image_raw`.
    pub camera_topic: String,
    /// The driver's namespace (`None`: `/<robot_name>_driver`, as kinova-ros names it).
    pub driver_namespace: Option<String>,
}

impl Default for RosConfig {
    fn default() -> Self {
        Self {
            master_uri: "http://localhost:11311".into(),
            camera_topic: "/camera/color/image_raw".into(),
            driver_namespace: None,
        }
    }
}

/// An arm file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Which plant.
    pub plant: ArmKind,
    /// The kinova-ros robot type (`m1n6s200`: the paper's Mico, 6 DOF, spherical wrist, two
    /// fingers); it names the driver's topics.
    pub robot_name: String,
    /// The ROS names.
    #[serde(default)]
    pub ros: RosConfig,
    /// Home pixel, heights and speeds (the same section as a scene's `robot`); its
    /// `base_yaw_rad` with [`ArmConfig::camera_yaw_rad`] gives the image-to-robot axes.
    #[serde(default)]
    pub robot: sandservo_scenes::RobotSpec,
    /// Yaw of the camera about the vertical, rad (0 with the paper's `base_yaw_rad` = π: the
    /// paper's sign convention, base `x` along image `-u`, base `y` along `+v`).
    #[serde(default)]
    pub camera_yaw_rad: f64,
    /// The workspace mask, a polygon in image pixels the tool may be sent to (empty: the whole
    /// image).
    #[serde(default)]
    pub workspace_px: Vec<[f64; 2]>,
    /// The tool's footprint in the image at tapping height, `[w, h]` px; when given it
    /// replaces the params' `tap.footprint_*_px` (the paper's 30 x 40 px).
    #[serde(default)]
    pub tool_footprint_px: Option<[u32; 2]>,
    /// Height of the sandbox floor in the robot base frame, m: the tool pose's `z` minus this
    /// is the tool's height above the floor, as the controller reads it.
    #[serde(default)]
    pub floor_z_m: f64,
    /// Rate of the velocity stream, Hz: the driver needs 100 Hz, or it stops the arm.
    #[serde(default = "default_command_rate")]
    pub command_rate_hz: f64,
    /// Log every command instead of publishing it (the camera and the pose are still read).
    #[serde(default)]
    pub dry_run: bool,
    /// The safety limits.
    pub safety: SafetyLimits,
}

fn default_command_rate() -> f64 {
    100.0
}

/// What can be wrong with an arm file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmConfigError {
    /// The file could not be read.
    #[error("{file}: {message}")]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        message: String,
    },
    /// Not valid TOML, or a field missing, unknown or of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// The parser's message (it names the field and the line).
        message: String,
    },
    /// A value out of its range.
    #[error("{file}: {message}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Which field and why.
        message: String,
    },
}

impl ArmConfig {
    /// Parses and checks TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, ArmConfigError> {
        let config: ArmConfig = toml::from_str(text).map_err(|e| ArmConfigError::Parse {
            file: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        config
            .validate()
            .map_err(|message| ArmConfigError::Invalid {
                file: origin.to_path_buf(),
                message,
            })?;
        Ok(config)
    }

    /// Reads an arm file (at most [`MAX_ARM_FILE_BYTES`]).
    pub fn from_path(path: &Path) -> Result<Self, ArmConfigError> {
        let text =
            sandservo_scenes::read_text_capped(path, MAX_ARM_FILE_BYTES).map_err(|message| {
                ArmConfigError::Io {
                    file: path.to_path_buf(),
                    message,
                }
            })?;
        Self::from_toml_str(&text, path)
    }

    fn validate(&self) -> Result<(), String> {
        let name_ok = !self.robot_name.is_empty()
            && self
                .robot_name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !name_ok {
            return Err(format!(
                "robot_name `{}` must be a kinova-ros robot type such as m1n6s200 (letters, \
                 digits, `_`)",
                self.robot_name
            ));
        }
        for (field, topic) in [
            ("ros.camera_topic", Some(self.ros.camera_topic.as_str())),
            ("ros.driver_namespace", self.ros.driver_namespace.as_deref()),
        ] {
            if let Some(t) = topic
                && !(t.starts_with('/') && t.len() > 1 && !t.contains(char::is_whitespace))
            {
                return Err(format!(
                    "{field} `{t}` must be an absolute ROS name (starting with `/`, no spaces)"
                ));
            }
        }
        if !self.ros.master_uri.starts_with("http://") {
            return Err(format!(
                "ros.master_uri `{}` must be an http:// URI such as http://localhost:11311",
                self.ros.master_uri
            ));
        }
        if !(self.camera_yaw_rad.is_finite()
            && self.robot.base_yaw_rad.is_finite()
            && self.floor_z_m.is_finite())
        {
            return Err("camera_yaw_rad, robot.base_yaw_rad and floor_z_m must be finite".into());
        }
        if !(self.command_rate_hz.is_finite() && (50.0..=1000.0).contains(&self.command_rate_hz)) {
            return Err(format!(
                "command_rate_hz {} must lie in [50, 1000] (the driver needs 100)",
                self.command_rate_hz
            ));
        }
        if self.workspace_px.iter().flatten().any(|c| !c.is_finite())
            || (!self.workspace_px.is_empty() && self.workspace_px.len() < 3)
        {
            return Err(
                "workspace_px must be empty or a polygon of at least 3 finite points".into(),
            );
        }
        if self
            .tool_footprint_px
            .is_some_and(|[w, h]| w == 0 || h == 0)
        {
            return Err("tool_footprint_px must be at least 1 x 1 px".into());
        }
        self.safety.validate()
    }

    /// The desired image `I*` of a run on the arm: `flag` (`--desired`), else the scene's
    /// image target; a scripted target needs the simulator and is refused.
    pub fn desired_image(
        flag: Option<&Path>,
        scene: &sandservo_scenes::Scene,
    ) -> Result<image::RgbImage, ArmConfigError> {
        let path = match (flag, &scene.target) {
            (Some(p), _) => p.to_path_buf(),
            (None, sandservo_scenes::Target::Image { path }) => path.clone(),
            (None, _) => {
                return Err(ArmConfigError::Invalid {
                    file: PathBuf::from(&scene.name),
                    message: "a run on the arm needs the desired image I*: --desired PNG, or a \
                              scene whose target is an image (a scripted target needs the \
                              simulator)"
                        .into(),
                });
            }
        };
        image::open(&path)
            .map(|i| i.to_rgb8())
            .map_err(|e| ArmConfigError::Io {
                file: path,
                message: format!("desired image: {e}"),
            })
    }

    /// Refuses the file in a build that cannot drive its plant.
    pub fn require_build(&self) -> Result<(), PlantError> {
        if self.plant.is_built() {
            Ok(())
        } else {
            Err(PlantError::NotBuilt {
                feature: self.plant.feature(),
            })
        }
    }

    /// The driver's namespace, `/<robot_name>_driver` unless the file gives one.
    pub fn driver_namespace(&self) -> String {
        self.ros
            .driver_namespace
            .clone()
            .unwrap_or_else(|| format!("/{}_driver", self.robot_name))
    }

    /// The driver's `kinova_msgs/PoseVelocity` input.
    pub fn cartesian_velocity_topic(&self) -> String {
        format!("{}/in/cartesian_velocity", self.driver_namespace())
    }

    /// The driver's `geometry_msgs/PoseStamped` tool pose.
    pub fn tool_pose_topic(&self) -> String {
        format!("{}/out/tool_pose", self.driver_namespace())
    }

    /// The driver's `kinova_msgs/HomeArm` service.
    pub fn home_arm_service(&self) -> String {
        format!("{}/in/home_arm", self.driver_namespace())
    }

    /// Puts the calibration into a scene and the controller's parameters: the robot's home
    /// pixel, heights, speeds and base yaw and the camera's yaw (the image-to-robot axes) into
    /// the scene, its workspace polygon when the file gives one, and the tool footprint into
    /// the params when the file gives one.
    pub fn calibrate(&self, scene: &mut sandservo_scenes::Scene, params: &mut Params) {
        scene.robot = self.robot.clone();
        scene.camera.yaw_rad = self.camera_yaw_rad;
        if !self.workspace_px.is_empty() {
            scene.workspace_px = self.workspace_px.clone();
        }
        params.servo.apply_scene(&scene.robot, &scene.camera);
        if let Some([w, h]) = self.tool_footprint_px {
            params.tap.footprint_width_px = w;
            params.tap.footprint_height_px = h;
        }
    }
}

#[cfg(test)]
// Defaults are compared exactly: they are the literals of the file.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
plant = "kinova"
robot_name = "m1n6s200"
[safety]
box_min_m = [-0.3, -0.65, 0.0]
box_max_m = [0.3, -0.2, 0.25]
"#;

    fn parse(text: &str) -> Result<ArmConfig, ArmConfigError> {
        ArmConfig::from_toml_str(text, Path::new("arm.toml"))
    }

    #[test]
    fn a_minimal_file_takes_the_drivers_names_and_the_papers_axes() {
        let c = parse(MINIMAL).expect("minimal");
        assert_eq!(
            c.cartesian_velocity_topic(),
            "/m1n6s200_driver/in/cartesian_velocity"
        );
        assert_eq!(c.tool_pose_topic(), "/m1n6s200_driver/out/tool_pose");
        assert_eq!(c.home_arm_service(), "/m1n6s200_driver/in/home_arm");
        assert_eq!(c.ros.camera_topic, "/camera/color/image_raw");
        assert_eq!(c.command_rate_hz, 100.0);
        assert_eq!(c.safety.max_speed_m_per_s, 0.05);
        assert!(!c.dry_run);
        let mut p = Params::default();
        p.servo.mounting = crate::servo::Mounting {
            base_x_in_image: [0.0, 1.0],
            base_y_in_image: [1.0, 0.0],
        };
        let mut scene = sandservo_scenes::Scene::builtin("push_small").expect("a scene");
        scene.camera.yaw_rad = 1.0;
        c.calibrate(&mut scene, &mut p);
        assert_eq!(scene.camera.yaw_rad, 0.0);
        let paper = crate::servo::Mounting::paper();
        for (a, b) in [
            (p.servo.mounting.base_x_in_image, paper.base_x_in_image),
            (p.servo.mounting.base_y_in_image, paper.base_y_in_image),
        ] {
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn the_shipped_arm_file_is_valid() {
        let text = include_str!("../../../config/arm/m1n6s200.toml");
        let c = parse(text).expect("config/arm/m1n6s200.toml");
        assert_eq!(c.plant, ArmKind::Kinova);
        assert_eq!(c.tool_footprint_px, Some([30, 40]));
        assert_eq!(c.workspace_px.len(), 4);
    }

    #[test]
    fn bad_files_name_the_field() {
        let cases = [
            (MINIMAL.replace("kinova", "ur5"), "unknown variant"),
            (MINIMAL.replace("m1n6s200", "m1n6 s200"), "robot_name"),
            (MINIMAL.replace("0.25]", "-0.1]"), "axis z"),
            (
                format!("{MINIMAL}\n[ros]\ncamera_topic = \"camera\""),
                "ros.camera_topic",
            ),
            (
                format!("command_rate_hz = 10.0\n{MINIMAL}"),
                "command_rate_hz",
            ),
            (
                format!("tool_footprint_px = [0, 40]\n{MINIMAL}"),
                "tool_footprint_px",
            ),
            (format!("colour = 1\n{MINIMAL}"), "unknown field"),
            (
                MINIMAL.replace("[safety]\n", "[safety]\nmax_speed_m_per_s = -1\n"),
                "safety.max_speed",
            ),
            (
                "plant = \"kinova\"\nrobot_name = \"m1n6s200\"".to_string(),
                "safety",
            ),
        ];
        for (text, want) in cases {
            let err = parse(&text).expect_err(want).to_string();
            assert!(
                err.contains(want) && err.contains("arm.toml"),
                "{want}: {err}"
            );
        }
    }

    #[test]
    fn a_scripted_target_needs_a_desired_image_on_the_arm() {
        let scene = sandservo_scenes::Scene::builtin("push_small").expect("a scripted scene");
        let err = ArmConfig::desired_image(None, &scene).expect_err("no image");
        assert!(err.to_string().contains("--desired PNG"), "{err}");
        let err = ArmConfig::desired_image(Some(Path::new("/nonexistent/i.png")), &scene)
            .expect_err("a missing file");
        assert!(err.to_string().contains("/nonexistent/i.png"), "{err}");
    }

    #[test]
    fn a_build_without_the_feature_refuses_the_arm() {
        let c = parse(MINIMAL).expect("minimal");
        let built = c.require_build();
        if cfg!(feature = "kinova") {
            assert!(built.is_ok(), "{built:?}");
        } else {
            let e = built.expect_err("built without the feature");
            assert!(e.to_string().contains("built without `kinova`"), "{e}");
        }
    }
}
