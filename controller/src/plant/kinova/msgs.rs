//! The ROS1 types the arm speaks, generated from the `.msg`/`.srv` files in `controller/ros`
//! (no ROS installation needed), and the conversions between them and the plant's types.

use image::RgbImage;

use crate::plant::VelocityCommand;

#[allow(missing_docs, clippy::all, clippy::pedantic, unused_qualifications)]
mod generated {
    roslibrust::generate_ros_types!("controller/ros");
}

pub use generated::{geometry_msgs, kinova_msgs, sensor_msgs, std_msgs};

/// Largest camera image accepted, pixels per side: a bigger (or corrupt) header would make the
/// plant allocate without bound.
pub const MAX_IMAGE_SIDE_PX: u32 = 4096;

/// The driver's velocity message for `command` (base frame; the driver's float32 fields).
pub fn pose_velocity(command: VelocityCommand) -> kinova_msgs::PoseVelocity {
    // The driver's fields are float32: the rounding is its precision, not a loss of ours.
    #[allow(clippy::cast_possible_truncation)]
    let f = |v: f64| v as f32;
    kinova_msgs::PoseVelocity {
        twist_linear_x: f(command.vx_m_per_s),
        twist_linear_y: f(command.vy_m_per_s),
        twist_linear_z: f(command.vz_m_per_s),
        twist_angular_x: 0.0,
        twist_angular_y: 0.0,
        twist_angular_z: f(command.wz_rad_per_s),
    }
}

/// The command a velocity message carries (the sim driver's side). Roll and pitch rates are
/// not part of the plant's commands; a message with them is refused.
pub fn velocity_command(msg: &kinova_msgs::PoseVelocity) -> Result<VelocityCommand, String> {
    if msg.twist_angular_x != 0.0 || msg.twist_angular_y != 0.0 {
        return Err(format!(
            "roll/pitch rates ({}, {}) rad/s: the tool's axis stays vertical",
            msg.twist_angular_x, msg.twist_angular_y
        ));
    }
    let c = VelocityCommand {
        vx_m_per_s: f64::from(msg.twist_linear_x),
        vy_m_per_s: f64::from(msg.twist_linear_y),
        vz_m_per_s: f64::from(msg.twist_linear_z),
        wz_rad_per_s: f64::from(msg.twist_angular_z),
    };
    if c.is_finite() {
        Ok(c)
    } else {
        Err(format!("non-finite command {c:?}"))
    }
}

/// Yaw about `z` of a unit quaternion `(x, y, z, w)`, rad.
pub fn yaw_rad(q: &geometry_msgs::Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// The quaternion of a rotation by `yaw_rad` about `z`.
pub fn quaternion_from_yaw(yaw_rad: f64) -> geometry_msgs::Quaternion {
    let (s, c) = (0.5 * yaw_rad).sin_cos();
    geometry_msgs::Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// An RGB image from a `sensor_msgs/Image` (`rgb8` or `bgr8`; rows `step` bytes apart).
pub fn rgb_image(msg: &sensor_msgs::Image) -> Result<RgbImage, String> {
    let (w, h) = (msg.width, msg.height);
    if w == 0 || h == 0 || w > MAX_IMAGE_SIDE_PX || h > MAX_IMAGE_SIDE_PX {
        return Err(format!(
            "camera image of {w} x {h} px (1 to {MAX_IMAGE_SIDE_PX} px a side)"
        ));
    }
    let bgr = match msg.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        other => {
            return Err(format!(
                "camera encoding `{other}`: set the camera to rgb8 or bgr8"
            ));
        }
    };
    let row = w as usize * 3;
    let step = msg.step as usize;
    if step < row || msg.data.len() < step * (h as usize - 1) + row {
        return Err(format!(
            "camera image {w} x {h} px with step {step} B carries {} B",
            msg.data.len()
        ));
    }
    let mut out = Vec::with_capacity(row * h as usize);
    for r in 0..h as usize {
        let line = &msg.data[r * step..r * step + row];
        if bgr {
            for px in line.chunks_exact(3) {
                out.extend_from_slice(&[px[2], px[1], px[0]]);
            }
        } else {
            out.extend_from_slice(line);
        }
    }
    RgbImage::from_raw(w, h, out).ok_or_else(|| "camera image buffer".to_string())
}

/// A `sensor_msgs/Image` (`rgb8`) of `image`.
pub fn image_msg(image: &RgbImage, header: std_msgs::Header) -> sensor_msgs::Image {
    sensor_msgs::Image {
        header,
        height: image.height(),
        width: image.width(),
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: image.width() * 3,
        data: image.as_raw().clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_round_trip_in_both_encodings() {
        let mut img = RgbImage::new(5, 3);
        img.put_pixel(1, 2, image::Rgb([10, 20, 30]));
        let msg = image_msg(&img, std_msgs::Header::default());
        assert_eq!(rgb_image(&msg).expect("rgb8"), img);
        let mut bgr = msg.clone();
        bgr.encoding = "bgr8".into();
        for px in bgr.data.chunks_exact_mut(3) {
            px.swap(0, 2);
        }
        // Padded rows: the step is larger than the row.
        let mut padded = bgr.clone();
        padded.step = 16;
        padded.data = bgr
            .data
            .chunks_exact(15)
            .flat_map(|r| r.iter().copied().chain([0])) // 15 + 1 bytes a row
            .collect();
        assert_eq!(rgb_image(&bgr).expect("bgr8"), img);
        assert_eq!(rgb_image(&padded).expect("padded"), img);
        let mut mono = msg.clone();
        mono.encoding = "mono8".into();
        assert!(
            rgb_image(&mono)
                .expect_err("mono8")
                .contains("rgb8 or bgr8")
        );
        let mut short = msg;
        short.data.truncate(20);
        assert!(rgb_image(&short).is_err());
    }

    #[test]
    fn yaw_and_velocities_convert_both_ways() {
        for yaw in [-3.0, -0.5, 0.0, 1.2, 3.1] {
            assert!((yaw_rad(&quaternion_from_yaw(yaw)) - yaw).abs() < 1e-12);
        }
        let c = VelocityCommand {
            vx_m_per_s: 0.01,
            vy_m_per_s: -0.02,
            vz_m_per_s: 0.03,
            wz_rad_per_s: 0.5,
        };
        let back = velocity_command(&pose_velocity(c)).expect("valid");
        assert!((back.vx_m_per_s - 0.01).abs() < 1e-7 && (back.wz_rad_per_s - 0.5).abs() < 1e-7);
        let mut tilted = pose_velocity(c);
        tilted.twist_angular_x = 0.1;
        assert!(velocity_command(&tilted).is_err());
    }
}
