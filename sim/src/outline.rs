//! Sand outlines given in image pixels (issue 38): a real contour continued straight beyond
//! its ends, or closed polygons traced from a photograph's sand mask. Both become closed
//! polygons in the image plane, tested even-odd; the initial bed maps each lattice column
//! through the camera onto its top plane and keeps the columns whose pixel is inside.

use crate::camera::Camera;
use crate::error::{SimError, invalid};

/// Closed polygons in image pixels; a point is inside when an odd number of them hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelOutline {
    polygons_px: Vec<Vec<[f64; 2]>>,
    /// Bounding box of every polygon, `[u_min, v_min, u_max, v_max]`.
    bounds_px: [f64; 4],
}

/// How far an open contour is continued beyond its ends, in multiples of its extent plus the
/// image's: far past any image edge, so that the continuation is straight wherever a pixel can
/// be imaged.
const CONTINUE_FACTOR: f64 = 4.0;

/// Points on the arc that closes an open contour round the far side.
const ARC_POINTS: usize = 64;

impl PixelOutline {
    /// The outline of closed polygons (each at least 3 points, all finite).
    pub fn polygons(polygons_px: Vec<Vec<[f64; 2]>>) -> Result<PixelOutline, SimError> {
        if polygons_px.is_empty() {
            return Err(invalid("initial.polygons_px", "no polygons"));
        }
        for (i, p) in polygons_px.iter().enumerate() {
            if p.len() < 3 {
                return Err(invalid(
                    "initial.polygons_px",
                    format!(
                        "polygon {i} has {} point(s); at least 3 are needed",
                        p.len()
                    ),
                ));
            }
            if p.iter().flatten().any(|v| !v.is_finite()) {
                return Err(invalid(
                    "initial.polygons_px",
                    format!("polygon {i} has a point that is not finite"),
                ));
            }
        }
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in polygons_px.iter().flatten() {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
        Ok(PixelOutline {
            polygons_px,
            bounds_px: b,
        })
    }

    /// The sand side of an open contour (at least 2 distinct points, in order along the edge),
    /// continued straight beyond both ends along its end segments: the closed polygon of the
    /// contour, its two continuations and a far arc, on whichever side holds `sand_px`.
    pub fn open_contour(
        contour_px: &[[f64; 2]],
        sand_px: [f64; 2],
        image_size_px: [u32; 2],
    ) -> Result<PixelOutline, SimError> {
        // Consecutive repeats carry no direction.
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(contour_px.len());
        for p in contour_px {
            if p.iter().any(|v| !v.is_finite()) || sand_px.iter().any(|v| !v.is_finite()) {
                return Err(invalid("initial.contour_px", "a point is not finite"));
            }
            if pts.last() != Some(p) {
                pts.push(*p);
            }
        }
        if pts.len() < 2 {
            return Err(invalid(
                "initial.contour_px",
                "fewer than 2 distinct points: no edge to follow",
            ));
        }
        let n = pts.len();
        let (mut cu, mut cv) = (0.0, 0.0);
        for p in &pts {
            cu += p[0] / n as f64;
            cv += p[1] / n as f64;
        }
        let extent = pts
            .iter()
            .map(|p| (p[0] - cu).hypot(p[1] - cv))
            .fold(0.0, f64::max);
        let diag = f64::from(image_size_px[0]).hypot(f64::from(image_size_px[1]));
        let far = CONTINUE_FACTOR * (extent + diag);
        let unit = |a: [f64; 2], b: [f64; 2]| {
            let (du, dv) = (b[0] - a[0], b[1] - a[1]);
            let l = du.hypot(dv);
            [du / l, dv / l]
        };
        let d0 = unit(pts[1], pts[0]);
        let d1 = unit(pts[n - 2], pts[n - 1]);
        let start = [pts[0][0] + far * d0[0], pts[0][1] + far * d0[1]];
        let end = [pts[n - 1][0] + far * d1[0], pts[n - 1][1] + far * d1[1]];
        let angle = |p: [f64; 2]| (p[1] - cv).atan2(p[0] - cu);
        let (a_end, a_start) = (angle(end), angle(start));
        let radius = 2.0 * far;
        let tau = std::f64::consts::TAU;
        // The two ways round from the continued end back to the continued start.
        let candidate = |ccw: bool| {
            let mut sweep = (a_start - a_end).rem_euclid(tau);
            if !ccw {
                sweep -= tau;
            }
            let mut poly = Vec::with_capacity(n + ARC_POINTS + 2);
            poly.push(start);
            poly.extend_from_slice(&pts);
            poly.push(end);
            for k in 0..=ARC_POINTS {
                let a = a_end + sweep * k as f64 / ARC_POINTS as f64;
                poly.push([cu + radius * a.cos(), cv + radius * a.sin()]);
            }
            poly
        };
        let (ccw, cw) = (candidate(true), candidate(false));
        let (in_ccw, in_cw) = (inside(&ccw, sand_px), inside(&cw, sand_px));
        let poly = match (in_ccw, in_cw) {
            (true, false) => ccw,
            (false, true) => cw,
            _ => {
                return Err(invalid(
                    "initial.sand_px",
                    format!(
                        "{sand_px:?} does not lie on one side of the contour (it is on the \
                         contour or the contour crosses its own continuation)"
                    ),
                ));
            }
        };
        PixelOutline::polygons(vec![poly])
    }

    /// Whether pixel `p` is inside (even-odd over every polygon).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let b = self.bounds_px;
        if p[0] < b[0] || p[0] > b[2] || p[1] < b[1] || p[1] > b[3] {
            return false;
        }
        self.polygons_px
            .iter()
            .filter(|poly| inside(poly, p))
            .count()
            % 2
            == 1
    }

    /// The polygons, image pixels.
    pub fn polygons_px(&self) -> &[Vec<[f64; 2]>] {
        &self.polygons_px
    }
}

/// Even-odd point-in-polygon (crossings of a ray along `+u`).
fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut odd = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let u = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < u {
                odd = !odd;
            }
        }
        j = i;
    }
    odd
}

/// A pixel outline seen through a camera on the horizontal plane `plane_z_m` (the bed's top):
/// which floor points `(x, y)` lie under sand.
#[derive(Debug, Clone)]
pub struct Footprint {
    outline: PixelOutline,
    camera: Camera,
    plane_z_m: f64,
}

impl Footprint {
    /// The outline as seen by `camera` on the plane `plane_z_m`.
    pub fn new(outline: PixelOutline, camera: Camera, plane_z_m: f64) -> Footprint {
        Footprint {
            outline,
            camera,
            plane_z_m,
        }
    }

    /// Whether the floor point `(x, y)` (world metres) is sand: its point on the top plane is
    /// imaged inside the outline.
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        self.camera
            .project([x_m, y_m, self.plane_z_m])
            .is_some_and(|p| self.outline.contains([p.u_px, p.v_px]))
    }

    /// The outline.
    pub fn outline(&self) -> &PixelOutline {
        &self.outline
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_open_contour_keeps_the_sand_side_and_continues_straight() {
        // A vertical edge at u = 300 from v = 200 to 280, sand on the left.
        let o = PixelOutline::open_contour(
            &[[300.0, 200.0], [300.0, 280.0]],
            [100.0, 240.0],
            [640, 480],
        )
        .expect("outline");
        assert!(o.contains([299.0, 240.0]));
        assert!(!o.contains([301.0, 240.0]));
        // Continued straight beyond both ends, to the image's edges and past them.
        assert!(o.contains([299.0, 5.0]) && !o.contains([301.0, 5.0]));
        assert!(o.contains([299.0, 470.0]) && !o.contains([301.0, 470.0]));
        // The same with the points in the other order.
        let r = PixelOutline::open_contour(
            &[[300.0, 280.0], [300.0, 200.0]],
            [100.0, 240.0],
            [640, 480],
        )
        .expect("outline");
        assert!(r.contains([299.0, 10.0]) && !r.contains([301.0, 400.0]));
    }

    #[test]
    fn a_sand_point_on_the_contour_or_a_point_contour_is_refused() {
        assert!(
            PixelOutline::open_contour(
                &[[300.0, 200.0], [300.0, 200.0]],
                [100.0, 240.0],
                [640, 480]
            )
            .is_err()
        );
        assert!(PixelOutline::polygons(vec![vec![[0.0, 0.0], [1.0, 1.0]]]).is_err());
    }

    #[test]
    fn polygons_are_even_odd() {
        let outer = vec![[10.0, 10.0], [100.0, 10.0], [100.0, 100.0], [10.0, 100.0]];
        let hole = vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]];
        let o = PixelOutline::polygons(vec![outer, hole]).expect("outline");
        assert!(o.contains([20.0, 20.0]));
        assert!(!o.contains([50.0, 50.0]));
        assert!(!o.contains([150.0, 50.0]));
    }
}
