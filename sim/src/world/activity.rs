//! The activity window: which grains are dynamic (near the tool, or still moving) and which
//! frozen grains keep their colliders (the shell around the dynamic ones).
//!
//! The whole pile is one Rapier island, so sleeping never helps during a push. Instead, a
//! grain is dynamic only while it lies within a margin of the tool (current and next pose), or
//! while it still moves; a slow grain outside the window is switched to fixed, and a fast grain
//! wakes its frozen neighbours so that slides propagate. The margin is wide ahead of and beside
//! a travelling (or turning, or descending) tool, where a push's compression front runs, and
//! shallow below it, behind it and around a still or rising tool, where it can reach nothing
//! soon. When no grain is dynamic (the tool in free air, the sand at rest) no physics runs at
//! all: the tool is moved kinematically.

use super::{SandWorld, dist2};
use crate::tool::ToolState;
use rapier3d::prelude::*;

/// The shell's reach: a frozen grain keeps its collider while its centre lies within this many
/// grain radii of a dynamic grain's (contact, 2 radii, plus more than a step's travel).
const SHELL_RADII: f32 = 3.0;

impl SandWorld {
    pub(super) fn set_dynamic(&mut self, i: usize, on: bool) {
        if self.grains.is_dynamic(i) == on {
            return;
        }
        if let Some(b) = self.physics.bodies.get_mut(self.grains.body(i)) {
            if on {
                b.set_body_type(RigidBodyType::Dynamic, true);
            } else {
                b.set_linvel(Vector::ZERO, false);
                b.set_body_type(RigidBodyType::Fixed, false);
            }
        }
        self.grains.set_dynamic_flag(i, on);
    }

    /// The tool's boxes at `state` as (centre, world-to-box rotation, half extents): what the
    /// activity window measures distances to.
    pub(super) fn tool_frames(&self, state: &ToolState) -> Vec<([f32; 3], Rotation, [f32; 3])> {
        state
            .boxes(&self.tool_shape)
            .iter()
            .map(|b| {
                let q = b.rotation_xyzw;
                let rot = Rotation::from_xyzw(q[0], q[1], q[2], q[3]);
                (b.center_m, rot.inverse(), b.half_extents_m)
            })
            .collect()
    }

    /// Updates which grains are dynamic for the step to `next`, and returns which grains'
    /// colliders the step needs (the shell, for [`SandWorld::apply_shell`]): the dynamic
    /// grains and the frozen ones within reach of one. The shell is marked in the same pass
    /// over the dynamic grains' neighbours as the wake-ups (one walk of the neighbour grid
    /// instead of two), then completed around the grains that pass woke.
    pub(super) fn update_activity(&mut self, next: &ToolState) -> Vec<bool> {
        if self.config.all_dynamic {
            for i in 0..self.grains.len() {
                self.set_dynamic(i, true);
            }
            return vec![true; self.grains.len()];
        }
        let m = self.config.activity_margin_m as f32;
        // The next pose is one step (< 2 mm) from the current one: the margin covers the sweep.
        let frames = self.tool_frames(next);
        // Hysteresis against flicker at the window's edge while the tool moves; a still tool
        // (an action's end, settling) lets grains freeze as soon as they leave the window.
        let v = next.velocity_m_per_s;
        let tool_moving = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() > 1e-3;
        let keep = if tool_moving { 1.5 * m } else { m };
        let below_scale = m / (self.config.activity_margin_below_m as f32).max(1e-4);
        let trailing_scale = m / (self.config.activity_margin_trailing_m as f32).max(1e-4);
        // Horizontal direction of travel; `None` while the tool travels no faster than 1 mm/s
        // horizontally (everything around it is then "behind" unless it comes down: a tool
        // pressing into sand displaces it sideways). A turning tool sweeps all around.
        let vxy = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let sweeping = next.yaw_rate_rad_per_s.abs() > 1e-3 || (vxy <= 1e-3 && v[2] < -1e-3);
        let travel = (vxy > 1e-3).then(|| [(v[0] / vxy) as f32, (v[1] / vxy) as f32]);
        // Per box: how far its back face lies behind its centre along the travel direction.
        let back_reach: Vec<f32> = frames
            .iter()
            .map(|(_, to_box, half)| {
                travel.map_or(0.0, |u| {
                    let b = (*to_box * Vector::new(u[0], u[1], 0.0)).abs();
                    b.x * half[0] + b.y * half[1] + b.z * half[2]
                })
            })
            .collect();
        // Distance from a grain centre to the nearest tool box (0 inside), scaled so that the
        // window's edge is at distance `m` in every direction, metres.
        let distance = |p: &[f32; 3]| {
            frames
                .iter()
                .zip(&back_reach)
                .map(|((c, to_box, half), reach)| {
                    let w = Vector::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                    let local = *to_box * w;
                    // Behind the box's back face (or anywhere around a box that does not
                    // travel horizontally) the tool cannot reach a grain soon: the shallow
                    // trailing margin applies.
                    let trailing =
                        !sweeping && travel.is_none_or(|u| w.x * u[0] + w.y * u[1] < -reach);
                    let side = if trailing { trailing_scale } else { 1.0 };
                    // Below a box the tool can only come down on a grain, at most v̄_z per
                    // step, so the window reaches less far: the vertical gap counts scaled up.
                    let below = local.z < -half[2];
                    let out = Vector::new(
                        (local.x.abs() - half[0]).max(0.0) * side,
                        (local.y.abs() - half[1]).max(0.0) * side,
                        (local.z.abs() - half[2]).max(0.0)
                            * if below { below_scale.max(side) } else { side },
                    );
                    out.length()
                })
                .fold(f32::MAX, f32::min)
        };
        // A frozen grain outside the boxes' bounding box grown by the margin cannot be within
        // the margin: skip the exact distance for the (many) far ones.
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for (c, to_box, half) in &frames {
            let m3 = Mat3::from_quat(to_box.inverse());
            for a in 0..3 {
                let row = m3.row(a);
                let ext = row.x.abs() * half[0] + row.y.abs() * half[1] + row.z.abs() * half[2];
                lo[a] = lo[a].min(c[a] - ext - m);
                hi[a] = hi[a].max(c[a] + ext + m);
            }
        }
        let freeze_v = self.config.freeze_speed_m_per_s as f32;
        let wake_v = self.config.wake_speed_m_per_s as f32;
        for i in 0..self.grains.len() {
            let p = &self.grains.centers_m()[i];
            if !self.grains.is_dynamic(i) && (0..3).any(|a| p[a] < lo[a] || p[a] > hi[a]) {
                continue;
            }
            let d = distance(p);
            if d < m {
                self.set_dynamic(i, true);
            } else if self.grains.is_dynamic(i)
                && self.grains.speeds_m_per_s()[i] < freeze_v
                && d > keep
            {
                self.set_dynamic(i, false);
            }
        }
        // Wake frozen grains next to fast grains (slides propagate) and frozen grains that a
        // dynamic grain presses into (a compression front propagates: a frozen grain is a rigid
        // obstacle only while nothing loads it). The same walk marks the shell: every grain
        // within `SHELL_RADII` radii of a dynamic one.
        let r = self.material.grain_radius_m as f32;
        let reach2 = (2.0 * r + self.material.cohesion_gap_m() as f32 + 0.2 * r).powi(2);
        let pressed2 = (2.0 * r * (1.0 - self.config.wake_overlap_ratio as f32)).powi(2);
        let shell2 = (SHELL_RADII * r).powi(2);
        let mut shell = vec![false; self.grains.len()];
        let mut to_wake = Vec::new();
        for i in 0..self.grains.len() {
            if !self.grains.is_dynamic(i) {
                continue;
            }
            let fast = self.grains.speeds_m_per_s()[i] > wake_v;
            let p = self.grains.centers_m()[i];
            self.grid.for_each_near(&p, |j| {
                let d2 = dist2(&p, &self.grains.centers_m()[j]);
                if d2 < shell2 {
                    shell[j] = true;
                }
                if !self.grains.is_dynamic(j) && ((fast && d2 < reach2) || d2 < pressed2) {
                    to_wake.push(j);
                }
            });
        }
        for &j in &to_wake {
            self.set_dynamic(j, true);
        }
        // Every dynamic grain keeps its collider (each also lies within its own reach).
        for (s, &d) in shell.iter_mut().zip(self.grains.dynamic_flags()) {
            *s |= d;
        }
        // The shell around the grains just woken (a grain woken twice is walked once).
        to_wake.sort_unstable();
        to_wake.dedup();
        for j in to_wake {
            let p = self.grains.centers_m()[j];
            self.grid.for_each_near(&p, |k| {
                if dist2(&p, &self.grains.centers_m()[k]) < shell2 {
                    shell[k] = true;
                }
            });
        }
        shell
    }

    /// Cell of the neighbour grid: wider than the cohesion range, the wake reach and the shell.
    pub(super) fn grid_cell_m(&self) -> f32 {
        let r = self.material.grain_radius_m as f32;
        (2.0 * r + self.material.cohesion_gap_m() as f32).max(SHELL_RADII * r)
    }

    /// Enables the colliders of the grains in `shell` (from [`SandWorld::update_activity`]:
    /// dynamic grains and frozen grains within [`SHELL_RADII`] radii of one, contact plus more
    /// than a step's travel), disables the rest.
    pub(super) fn apply_shell(&mut self, shell: &[bool]) {
        for (i, &w) in shell.iter().enumerate() {
            if w != self.grains.is_enabled(i) {
                if let Some(c) = self.physics.colliders.get_mut(self.grains.colliders()[i]) {
                    c.set_enabled(w);
                }
                self.grains.set_enabled_flag(i, w);
            }
        }
    }

    /// Grains whose colliders currently take part in collision detection.
    pub fn enabled_grains(&self) -> usize {
        self.grains.enabled_count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tool::ToolCommand;
    use crate::world::fixtures::small_bed;

    /// The shell by its definition: the dynamic grains and every grain within `SHELL_RADII`
    /// radii of one, by brute force over all pairs.
    fn brute_force_shell(w: &SandWorld) -> Vec<bool> {
        let c = w.grains.centers_m();
        let reach2 = (SHELL_RADII * w.material.grain_radius_m as f32).powi(2);
        (0..c.len())
            .map(|k| {
                w.grains.is_dynamic(k)
                    || (0..c.len()).any(|i| w.grains.is_dynamic(i) && dist2(&c[i], &c[k]) < reach2)
            })
            .collect()
    }

    #[test]
    fn the_shell_is_every_grain_within_reach_of_a_dynamic_one() {
        // The tool just above the bed's front edge, at the push height.
        let mut w = small_bed([0.03, 0.0, 0.004], 0.0).expect("the bed builds");
        // Push into the bed's front edge: grains wake, move, press on frozen ones and freeze.
        w.set_command(ToolCommand::from_world(-0.05, 0.0, 0.0, w.base_yaw_rad))
            .expect("valid command");
        let (mut checked, mut woken_steps, mut frozen_in_shell) = (0, 0, 0);
        for step in 0..120 {
            if step % 4 == 0 {
                // What `step` does first, then the check against the definition.
                let next = w
                    .tool
                    .advanced(&w.tool_limits, w.base_yaw_rad, w.config.dt_s);
                if w.grid_stale {
                    let cell = w.grid_cell_m();
                    w.grid.rebuild(w.grains.centers_m(), cell);
                    w.grid_stale = false;
                }
                let before = w.grains.dynamic_count();
                let shell = w.update_activity(&next);
                let want = brute_force_shell(&w);
                assert!(
                    shell == want,
                    "step {step}: the shell differs from its definition"
                );
                checked += 1;
                woken_steps += usize::from(w.grains.dynamic_count() > before);
                frozen_in_shell += shell
                    .iter()
                    .enumerate()
                    .filter(|&(i, &s)| s && !w.grains.is_dynamic(i))
                    .count();
            }
            w.step();
        }
        assert_eq!(checked, 30);
        // The check saw frozen grains kept in the shell and grains becoming dynamic in the
        // checked calls (the window's and the wake pass's; that the wake pass's neighbourhoods
        // are needed was checked by dropping its walk, which fails this test).
        assert!(frozen_in_shell > 0, "no frozen grain was in the shell");
        assert!(woken_steps > 0, "no checked call made a grain dynamic");
    }
}
