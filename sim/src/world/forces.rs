//! Cohesion application: the liquid-bridge force law of [`crate::cohesion`] summed over each
//! dynamic grain's neighbours and handed to Rapier as an external force before each step.

use super::{SandWorld, dist2};
use crate::cohesion::bridge_force_n;
use rapier3d::prelude::*;

impl SandWorld {
    /// Resets the grains' forces and applies the liquid-bridge cohesion to dynamic grains.
    pub(super) fn apply_cohesion(&mut self) {
        let f_c = self.material.cohesion_force_n() as f32;
        let r = self.material.grain_radius_m as f32;
        let gap = self.material.cohesion_gap_m() as f32;
        let need_forces = f_c > 0.0;
        let reach2 = (2.0 * r + gap).powi(2);
        for i in 0..self.grains.len() {
            if !self.grains.is_dynamic(i) {
                continue;
            }
            let mut f = [0.0f32; 3];
            if need_forces {
                let centers = self.grains.centers_m();
                let p = centers[i];
                self.grid.for_each_near(&p, |j| {
                    if j == i {
                        return;
                    }
                    let q = centers[j];
                    let d2 = dist2(&p, &q);
                    if d2 >= reach2 || d2 <= 0.0 {
                        return;
                    }
                    let d = d2.sqrt();
                    let mag = bridge_force_n(d, r, gap, f_c);
                    for a in 0..3 {
                        f[a] += mag * (q[a] - p[a]) / d;
                    }
                });
            }
            if let Some(b) = self.physics.bodies.get_mut(self.grains.body(i)) {
                b.reset_forces(false);
                if need_forces {
                    b.add_force(Vector::new(f[0], f[1], f[2]), false);
                }
            }
        }
    }
}
