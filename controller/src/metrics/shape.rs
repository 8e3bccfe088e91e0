//! Shape metrics the paper does not use, for the testbed's reports: sand-mask IoU and the
//! Chamfer distance between contours.

use image::GrayImage;

use crate::error::{ControllerError, Result};

/// Intersection over union of two masks (non-zero = in), in `[0, 1]`; 1 when both are empty.
pub fn mask_iou(a: &GrayImage, b: &GrayImage) -> Result<f64> {
    for (m, what) in [(a, "first mask"), (b, "second mask")] {
        if m.width() == 0 || m.height() == 0 {
            return Err(ControllerError::EmptyImage { what });
        }
    }
    if a.dimensions() != b.dimensions() {
        return Err(ControllerError::SizeMismatch {
            what: "mask IoU",
            current_px: [a.width(), a.height()],
            desired_px: [b.width(), b.height()],
        });
    }
    let (mut inter, mut union) = (0u64, 0u64);
    for (&x, &y) in a.as_raw().iter().zip(b.as_raw()) {
        let (x, y) = (x != 0, y != 0);
        inter += u64::from(x && y);
        union += u64::from(x || y);
    }
    Ok(if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    })
}

/// Symmetric Chamfer distance between two point sets, px: the mean, over both directions, of
/// each point's distance to the nearest point of the other set,
/// `(mean_a min_b |a - b| + mean_b min_a |a - b|) / 2`. Exact (`O(|a| |b|)`), fine for
/// contours of a few thousand pixels.
pub fn chamfer_distance_px(a: &[[f64; 2]], b: &[[f64; 2]]) -> Result<f64> {
    let finite = |s: &[[f64; 2]]| s.iter().flatten().all(|c| c.is_finite());
    if a.is_empty() || !finite(a) {
        return Err(ControllerError::BadContour {
            what: "first Chamfer set",
        });
    }
    if b.is_empty() || !finite(b) {
        return Err(ControllerError::BadContour {
            what: "second Chamfer set",
        });
    }
    let one_way = |from: &[[f64; 2]], to: &[[f64; 2]]| {
        from.iter()
            .map(|p| {
                to.iter()
                    .map(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2))
                    .fold(f64::INFINITY, f64::min)
                    .sqrt()
            })
            .sum::<f64>()
            / from.len() as f64
    };
    Ok(0.5 * (one_way(a, b) + one_way(b, a)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn iou_of_overlapping_rectangles() {
        let rect = |u0: u32, u1: u32| {
            GrayImage::from_fn(10, 10, |u, _| {
                Luma([if (u0..u1).contains(&u) { 255 } else { 0 }])
            })
        };
        // Columns 0..6 and 3..9: intersection 3 columns, union 9.
        let iou = mask_iou(&rect(0, 6), &rect(3, 9)).expect("same size");
        assert!((iou - 3.0 / 9.0).abs() < 1e-12);
        let empty = GrayImage::new(10, 10);
        assert!((mask_iou(&empty, &empty).expect("same size") - 1.0).abs() < 1e-12);
        assert!(mask_iou(&rect(0, 6), &empty).expect("same size").abs() < 1e-12);
    }

    #[test]
    fn chamfer_of_shifted_sets() {
        let a: Vec<[f64; 2]> = (0..50).map(|v| [10.0, f64::from(v)]).collect();
        let b: Vec<[f64; 2]> = a.iter().map(|p| [p[0] + 3.0, p[1]]).collect();
        assert!((chamfer_distance_px(&a, &b).expect("non-empty") - 3.0).abs() < 1e-12);
        assert!(chamfer_distance_px(&a, &a).expect("non-empty").abs() < 1e-12);
        assert!(chamfer_distance_px(&a, &[]).is_err());
    }
}
