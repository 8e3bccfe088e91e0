//! A sand mask traced as closed polygons (OpenCV `findContours`, every contour with its holes,
//! `CHAIN_APPROX_SIMPLE`): how a photograph of real sand becomes an initial bed's outline in
//! the simulator (issue 38, `kind = "image"`).

use image::GrayImage;
use opencv::core::{Point, Vector};
use opencv::imgproc;

use crate::cv;
use crate::error::Result;

/// The outlines of `sand_mask`'s blobs and holes (even-odd: a hole's polygon lies inside its
/// blob's), through the boundary pixels' centres, px; blobs and holes under `min_area_px`
/// are dropped (specks on the floor, pores in the sand).
pub fn sand_outline(sand_mask: &GrayImage, min_area_px: f64) -> Result<Vec<Vec<[f64; 2]>>> {
    let mat = cv::gray_mat("sand mask", sand_mask)?;
    let mut contours: Vector<Vector<Point>> = Vector::new();
    imgproc::find_contours(
        &mat,
        &mut contours,
        imgproc::RETR_LIST,
        imgproc::CHAIN_APPROX_SIMPLE,
        Point::new(0, 0),
    )?;
    let mut out = Vec::new();
    for c in contours.iter() {
        if c.len() < 3 || imgproc::contour_area_def(&c)? < min_area_px {
            continue;
        }
        out.push(c.iter().map(|p| [f64::from(p.x), f64::from(p.y)]).collect());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_with_a_hole_is_two_polygons() {
        let mut mask = GrayImage::new(100, 80);
        for (x, y, p) in mask.enumerate_pixels_mut() {
            let outer = (10..60).contains(&x) && (10..50).contains(&y);
            let hole = (25..35).contains(&x) && (25..35).contains(&y);
            let speck = x == 80 && y == 70;
            if (outer && !hole) || speck {
                p[0] = 255;
            }
        }
        let polys = sand_outline(&mask, 20.0).expect("outline");
        assert_eq!(polys.len(), 2, "{polys:?}");
        let us: Vec<f64> = polys.iter().flatten().map(|p| p[0]).collect();
        assert!(us.iter().all(|u| (10.0..=59.0).contains(u)));
    }
}
