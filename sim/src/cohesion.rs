//! Cohesion between grains: a uniform neighbour grid and the liquid-bridge force law.
//!
//! The force between two grains of radius `r` at surface gap `g = |x_j - x_i| - 2r` is
//! `F_c` while they touch (`g <= 0`), fades linearly to zero at the rupture gap `δ`, and is
//! zero beyond: `F(g) = F_c * clamp(1 - g / δ, 0, 1)`, along the line of centres. It acts
//! between grains only (never grain-tool or grain-box), and re-forms on any new contact.

/// A uniform grid over grain centres, rebuilt each step by counting sort.
#[derive(Debug, Default, Clone)]
pub(crate) struct NeighbourGrid {
    cell_m: f32,
    origin_m: [f32; 3],
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c + 1]` indexes `sorted` for cell `c`.
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    cell_of: Vec<u32>,
    /// Scratch for the scatter pass (kept to avoid an allocation per rebuild).
    fill: Vec<u32>,
}

impl NeighbourGrid {
    /// Rebuilds the grid over `centers`, with cells at least `cell_m` wide.
    pub(crate) fn rebuild(&mut self, centers: &[[f32; 3]], cell_m: f32) {
        self.cell_m = cell_m;
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in centers {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if centers.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        self.origin_m = lo;
        // A grain flung far away (frictionless sand splashing out of the box and falling)
        // would stretch a grid of `cell_m` cells to billions of cells: past
        // `max_cells(grains)` the cells grow instead. Larger cells still hold every pair
        // within `cell_m` in neighbouring cells; a bed in the box never comes near the cap.
        let cap = max_cells(centers.len());
        let mut cell = cell_m;
        loop {
            for a in 0..3 {
                let n = ((hi[a] - lo[a]) / cell).floor();
                self.dims[a] = if n.is_finite() && n >= 0.0 {
                    (n as usize).saturating_add(1).min(cap)
                } else {
                    1
                };
            }
            let ncell = self
                .dims
                .iter()
                .fold(1usize, |acc, d| acc.saturating_mul(*d));
            if ncell <= cap {
                break;
            }
            cell *= ((ncell as f32 / cap as f32).cbrt()).max(1.01);
        }
        self.cell_m = cell;
        let ncell = self.dims[0] * self.dims[1] * self.dims[2];
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        self.cell_of.clear();
        self.cell_of.reserve(centers.len());
        for p in centers {
            let c = self.cell_index(self.coords(p));
            self.cell_of.push(c as u32);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.sorted.clear();
        self.sorted.resize(centers.len(), 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.cell_start);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.fill[c as usize];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// The cells in use (`dims` multiplied out).
    #[cfg(test)]
    fn cells(&self) -> usize {
        self.dims.iter().product()
    }

    fn coords(&self, p: &[f32; 3]) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let f = ((p[a] - self.origin_m[a]) / self.cell_m).floor();
            c[a] = (f.max(0.0) as usize).min(self.dims[a] - 1);
        }
        c
    }

    fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Calls `f(j)` for every grain `j` in the 27 cells around `p` (including `p`'s own cell).
    pub(crate) fn for_each_near(&self, p: &[f32; 3], mut f: impl FnMut(usize)) {
        if self.sorted.is_empty() {
            return;
        }
        let c = self.coords(p);
        let lo = |a: usize| c[a].saturating_sub(1);
        let hi = |a: usize| (c[a] + 1).min(self.dims[a] - 1);
        for z in lo(2)..=hi(2) {
            for y in lo(1)..=hi(1) {
                let row = (z * self.dims[1] + y) * self.dims[0];
                let start = self.cell_start[row + lo(0)] as usize;
                let end = self.cell_start[row + hi(0) + 1] as usize;
                for &j in &self.sorted[start..end] {
                    f(j as usize);
                }
            }
        }
    }
}

/// The most cells a grid over `grains` grain centres may have: 64 per grain (a settled bed
/// needs about 10), at least 2^15.
fn max_cells(grains: usize) -> usize {
    grains.saturating_mul(64).max(1 << 15)
}

/// The bridge force law for one pair: magnitude in newtons (>= 0, attractive).
#[inline]
pub(crate) fn bridge_force_n(center_distance_m: f32, radius_m: f32, gap_m: f32, f_c_n: f32) -> f32 {
    let gap = center_distance_m - 2.0 * radius_m;
    if gap <= 0.0 {
        f_c_n
    } else if gap < gap_m {
        f_c_n * (1.0 - gap / gap_m)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_is_constant_in_contact_and_fades_to_zero_at_the_gap() {
        let r = 0.003;
        let g = 0.0003;
        assert!((bridge_force_n(0.0059, r, g, 1.0) - 1.0).abs() < 1e-6);
        assert!((bridge_force_n(0.006 + 0.00015, r, g, 1.0) - 0.5).abs() < 1e-3);
        assert!(bridge_force_n(0.006 + 0.00031, r, g, 1.0) <= 0.0);
    }

    #[test]
    fn a_grain_flung_far_away_does_not_blow_the_grid_up() {
        // A bed of 400 grains and one 100 m below it: 4096^3 cells of 8 mm before the cap.
        let mut pts: Vec<[f32; 3]> = (0..400)
            .map(|i| {
                let f = i as f32;
                [(f * 0.37).sin() * 0.05, (f * 0.73).cos() * 0.05, 0.01]
            })
            .collect();
        pts.push([0.0, 0.0, -100.0]);
        let mut grid = NeighbourGrid::default();
        grid.rebuild(&pts, 0.008);
        assert!(
            grid.cells() <= max_cells(pts.len()),
            "{} cells",
            grid.cells()
        );
        // Still every neighbour: grain 0 finds the ones within a cell of it.
        let mut found = Vec::new();
        grid.for_each_near(&pts[0], |j| found.push(j));
        for (j, p) in pts.iter().enumerate() {
            let d: f32 = (0..3)
                .map(|a| (p[a] - pts[0][a]).powi(2))
                .sum::<f32>()
                .sqrt();
            if d < 0.008 {
                assert!(found.contains(&j), "neighbour {j} at {d} m missed");
            }
        }
    }

    #[test]
    fn grid_finds_every_neighbour_within_one_cell() {
        let pts: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let f = i as f32;
                [
                    (f * 0.37).sin() * 0.05,
                    (f * 0.73).cos() * 0.05,
                    (f * 0.11).sin() * 0.02,
                ]
            })
            .collect();
        let mut grid = NeighbourGrid::default();
        let cell = 0.01;
        grid.rebuild(&pts, cell);
        for (i, p) in pts.iter().enumerate() {
            let mut found = Vec::new();
            grid.for_each_near(p, |j| found.push(j));
            for (j, q) in pts.iter().enumerate() {
                let d2: f32 = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum();
                if d2 < cell * cell {
                    assert!(found.contains(&j), "{i} misses {j}");
                }
            }
        }
    }
}
