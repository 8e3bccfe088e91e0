//! Ground truth for metrics (never given to the controller): a heightmap of the sand's top
//! surface on a regular grid, the top-down occupancy mask, and grain accounting.

/// A heightmap of the sand's top surface over the sandbox floor.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Heightmap {
    /// Cell size, metres.
    pub cell_m: f64,
    /// World `x, y` of the lower-left corner of cell `(0, 0)`, metres.
    pub origin_m: [f64; 2],
    /// Cells along `x`.
    pub nx: usize,
    /// Cells along `y`.
    pub ny: usize,
    /// Top of the sand in each cell, metres above the floor (0: bare floor); row-major, `y` rows.
    pub height_m: Vec<f64>,
}

/// Most cells of a heightmap (16M: 128 MiB of heights).
pub const MAX_CELLS: usize = 1 << 24;

impl Heightmap {
    /// Builds the heightmap of grains of radius `radius_m` over a `size_m` floor centred on
    /// the origin: each cell holds the highest sphere surface over its centre.
    pub fn from_grains(
        centers_m: &[[f32; 3]],
        radius_m: f64,
        size_m: [f64; 2],
        cell_m: f64,
    ) -> Self {
        // Cells per side, as floats first: a huge floor or a tiny (or non-finite) cell must not
        // overflow or wrap the grid size. The world's box is at most 5 m a side
        // (`MAX_BOX_SIDE_M`), 2,500 cells of 2 mm; a direct call beyond `MAX_CELLS` gets
        // coarser cells instead of an allocation that cannot succeed.
        let mut cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            f64::MAX
        };
        let side = |len: f64, cell: f64| {
            let n = (len / cell).ceil();
            if n.is_finite() {
                n.clamp(1.0, MAX_CELLS as f64) as usize
            } else {
                1
            }
        };
        let (mut nx, mut ny) = (side(size_m[0], cell_m), side(size_m[1], cell_m));
        while nx.saturating_mul(ny) > MAX_CELLS {
            cell_m *= 1.05;
            (nx, ny) = (side(size_m[0], cell_m), side(size_m[1], cell_m));
        }
        let origin_m = [-size_m[0] / 2.0, -size_m[1] / 2.0];
        let mut height_m = vec![0.0f64; nx * ny];
        let r = radius_m;
        for c in centers_m {
            let (x, y, z) = (f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
            let i0 = (((x - r - origin_m[0]) / cell_m).floor().max(0.0)) as usize;
            let i1 = ((((x + r - origin_m[0]) / cell_m).floor()).max(0.0) as usize).min(nx - 1);
            let j0 = (((y - r - origin_m[1]) / cell_m).floor().max(0.0)) as usize;
            let j1 = ((((y + r - origin_m[1]) / cell_m).floor()).max(0.0) as usize).min(ny - 1);
            for j in j0..=j1 {
                let cy = origin_m[1] + (j as f64 + 0.5) * cell_m;
                for i in i0..=i1 {
                    let cx = origin_m[0] + (i as f64 + 0.5) * cell_m;
                    let d2 = (cx - x).powi(2) + (cy - y).powi(2);
                    if d2 <= r * r {
                        let top = z + (r * r - d2).sqrt();
                        let h = &mut height_m[j * nx + i];
                        if top > *h {
                            *h = top;
                        }
                    }
                }
            }
        }
        Heightmap {
            cell_m,
            origin_m,
            nx,
            ny,
            height_m,
        }
    }

    /// Height at world `(x, y)` (nearest cell), metres; 0 outside the grid.
    pub fn at(&self, x_m: f64, y_m: f64) -> f64 {
        let i = ((x_m - self.origin_m[0]) / self.cell_m).floor();
        let j = ((y_m - self.origin_m[1]) / self.cell_m).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return 0.0;
        }
        self.height_m[j as usize * self.nx + i as usize]
    }

    /// World `(x, y)` of cell `(i, j)`'s centre.
    pub fn cell_center_m(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (i as f64 + 0.5) * self.cell_m,
            self.origin_m[1] + (j as f64 + 0.5) * self.cell_m,
        ]
    }

    /// Mean height over the cells whose centres lie in the rectangle, metres.
    pub fn mean_in(&self, x_m: [f64; 2], y_m: [f64; 2]) -> f64 {
        let mut sum = 0.0;
        let mut n = 0usize;
        for j in 0..self.ny {
            for i in 0..self.nx {
                let [cx, cy] = self.cell_center_m(i, j);
                if cx >= x_m[0] && cx <= x_m[1] && cy >= y_m[0] && cy <= y_m[1] {
                    sum += self.height_m[j * self.nx + i];
                    n += 1;
                }
            }
        }
        if n == 0 { 0.0 } else { sum / n as f64 }
    }

    /// Root-mean-square difference to another heightmap of the same grid, metres.
    pub fn rms_difference_m(&self, other: &Heightmap) -> Option<f64> {
        if self.nx != other.nx || self.ny != other.ny {
            return None;
        }
        let n = self.height_m.len().max(1) as f64;
        let s: f64 = self
            .height_m
            .iter()
            .zip(&other.height_m)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        Some((s / n).sqrt())
    }

    /// The heightmap low-passed by a square box mean `window_m` wide (rounded to an odd number
    /// of cells, at least one; cells beyond the grid do not count): the surface at the scale a
    /// shape is judged at, without the grain-by-grain relief beneath it.
    pub fn box_mean(&self, window_m: f64) -> Heightmap {
        let cells = if window_m.is_finite() && window_m > 0.0 {
            (window_m / self.cell_m).round()
        } else {
            1.0
        };
        let half = ((cells.clamp(1.0, self.nx.max(self.ny) as f64) as usize).saturating_sub(1)) / 2;
        if half == 0 {
            return self.clone();
        }
        let (nx, ny) = (self.nx, self.ny);
        // Separable: a running mean along x, then along y; each cell averages the cells of its
        // window that exist.
        let mean_1d = |src: &[f64], len: usize, at: &dyn Fn(usize) -> usize, out: &mut [f64]| {
            let mut prefix = vec![0.0f64; len + 1];
            for k in 0..len {
                prefix[k + 1] = prefix[k] + src[at(k)];
            }
            for k in 0..len {
                let (a, b) = (k.saturating_sub(half), (k + half).min(len - 1));
                out[at(k)] = (prefix[b + 1] - prefix[a]) / (b + 1 - a) as f64;
            }
        };
        let mut rows = vec![0.0f64; nx * ny];
        for j in 0..ny {
            mean_1d(&self.height_m, nx, &|i| j * nx + i, &mut rows);
        }
        let mut height_m = vec![0.0f64; nx * ny];
        for i in 0..nx {
            mean_1d(&rows, ny, &|j| j * nx + i, &mut height_m);
        }
        Heightmap {
            cell_m: self.cell_m,
            origin_m: self.origin_m,
            nx,
            ny,
            height_m,
        }
    }

    /// Intersection over union of the occupancy masks (cells higher than `min_height_m`) of
    /// two heightmaps of the same grid; `None` for different grids or two empty masks.
    pub fn occupancy_iou(&self, other: &Heightmap, min_height_m: f64) -> Option<f64> {
        if self.nx != other.nx || self.ny != other.ny {
            return None;
        }
        let (mut inter, mut union) = (0usize, 0usize);
        for (a, b) in self.height_m.iter().zip(&other.height_m) {
            let (a, b) = (*a > min_height_m, *b > min_height_m);
            inter += usize::from(a && b);
            union += usize::from(a || b);
        }
        (union > 0).then(|| inter as f64 / union as f64)
    }

    /// The top-down occupancy mask: cells where the sand is higher than `min_height_m`.
    pub fn occupancy(&self, min_height_m: f64) -> Vec<bool> {
        self.height_m.iter().map(|h| *h > min_height_m).collect()
    }
}

/// Grain accounting: every grain is in the box, or it is lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GrainCount {
    /// Grains in the world.
    pub total: usize,
    /// Grains outside the box interior or under the floor.
    pub lost: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_or_degenerate_floors_give_a_bounded_grid() {
        let grains = [[0.0f32, 0.0, 0.003]];
        for (size, cell) in [
            ([1e9, 1e9], 0.002),
            ([0.4, 0.3], 1e-12),
            ([f64::NAN, 0.3], 0.002),
            ([0.4, 0.3], f64::NAN),
        ] {
            let h = Heightmap::from_grains(&grains, 0.003, size, cell);
            assert!(
                h.nx * h.ny <= MAX_CELLS && h.nx >= 1 && h.ny >= 1,
                "{size:?} {cell}"
            );
            assert_eq!(h.height_m.len(), h.nx * h.ny);
        }
        let h = Heightmap::from_grains(&grains, 0.003, [0.4, 0.3], 0.002);
        assert_eq!((h.nx, h.ny), (200, 150), "ordinary floors keep their cells");
    }

    fn grid(nx: usize, ny: usize, height_m: Vec<f64>) -> Heightmap {
        Heightmap {
            cell_m: 0.002,
            origin_m: [0.0, 0.0],
            nx,
            ny,
            height_m,
        }
    }

    #[test]
    fn box_mean_averages_the_window_that_exists() {
        // One 9 mm spike on a 5 x 4 grid of 2 mm cells, a 6 mm window (3 cells).
        let mut h = vec![0.0; 20];
        h[2 * 5 + 2] = 0.009;
        let m = grid(5, 4, h).box_mean(0.006);
        let at = |i: usize, j: usize| m.height_m[j * 5 + i];
        assert!((at(2, 2) - 0.001).abs() < 1e-12, "centre: 9 cells");
        assert!((at(1, 1) - 0.001).abs() < 1e-12, "a corner of its window");
        assert!(at(0, 0).abs() < 1e-15, "out of reach");
        // At the grid's edge the window has 2 x 3 cells.
        assert!((at(2, 3) - 0.0015).abs() < 1e-12, "{}", at(2, 3));
        // Volume is kept away from the edges; a flat map stays flat; a window under one cell
        // (or a bad one) changes nothing.
        let flat = grid(5, 4, vec![0.02; 20]);
        assert!(
            flat.box_mean(0.01)
                .height_m
                .iter()
                .all(|v| (v - 0.02).abs() < 1e-12)
        );
        for w in [0.001, 0.0, f64::NAN, -1.0] {
            assert_eq!(flat.box_mean(w), flat);
        }
        assert_eq!(
            grid(5, 4, vec![0.0; 20]).box_mean(1e9).nx,
            5,
            "huge windows clamp"
        );
    }
}
