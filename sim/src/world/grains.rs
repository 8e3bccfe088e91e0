//! The grains of a world: one struct holding every per-grain fact.
//!
//! Stored as columns (structure of arrays) rather than a `Vec` of grain records because the
//! renderer, the neighbour grid and the ground truth each take one column as a plain slice
//! (`&[[f32; 3]]` centres, `&[f32]` albedo) without copying. The columns are private: every
//! change goes through methods that keep them the same length.

use rapier3d::prelude::{ColliderHandle, RigidBodyHandle};

/// Every grain's Rapier handles, activity flags and cached state.
#[derive(Debug, Clone, Default)]
pub(crate) struct Grains {
    bodies: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    /// Whether the grain's body is dynamic (else fixed by the activity window).
    dynamic: Vec<bool>,
    /// Whether the grain's collider takes part in collision detection: dynamic grains and the
    /// frozen grains within reach of one (the shell); deeper frozen grains are switched off so
    /// that Rapier's narrow phase does not walk their ~40k resting pairs every step.
    enabled: Vec<bool>,
    /// Centres, world metres, as of the last physics step.
    centers_m: Vec<[f32; 3]>,
    /// Speeds, m/s, as of the last physics step (0 while frozen).
    speeds_m_per_s: Vec<f32>,
    /// The renderer's per-grain albedo multiplier, fixed at creation.
    albedo: Vec<f32>,
    /// Whether the grain lies in loose sand (set at creation, cleared when the tool's face
    /// presses it).
    loose: Vec<bool>,
    /// How many of `loose` are set (so that worlds without loose sand skip the press test).
    loose_count: usize,
}

/// One grain as it is added.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NewGrain {
    pub(crate) body: RigidBodyHandle,
    pub(crate) collider: ColliderHandle,
    pub(crate) center_m: [f32; 3],
    pub(crate) albedo: f32,
    pub(crate) loose: bool,
}

impl Grains {
    /// An empty set with room for `n` grains.
    pub(crate) fn with_capacity(n: usize) -> Self {
        Grains {
            bodies: Vec::with_capacity(n),
            colliders: Vec::with_capacity(n),
            dynamic: Vec::with_capacity(n),
            enabled: Vec::with_capacity(n),
            centers_m: Vec::with_capacity(n),
            speeds_m_per_s: Vec::with_capacity(n),
            albedo: Vec::with_capacity(n),
            loose: Vec::with_capacity(n),
            loose_count: 0,
        }
    }

    /// Adds a dynamic, enabled grain at rest.
    pub(crate) fn push(&mut self, g: NewGrain) {
        self.bodies.push(g.body);
        self.colliders.push(g.collider);
        self.dynamic.push(true);
        self.enabled.push(true);
        self.centers_m.push(g.center_m);
        self.speeds_m_per_s.push(0.0);
        self.albedo.push(g.albedo);
        self.loose.push(g.loose);
        self.loose_count += usize::from(g.loose);
    }

    /// Number of grains.
    pub(crate) fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Grain `i`'s rigid body.
    pub(crate) fn body(&self, i: usize) -> RigidBodyHandle {
        self.bodies[i]
    }

    /// All rigid bodies, in grain order.
    pub(crate) fn bodies(&self) -> &[RigidBodyHandle] {
        &self.bodies
    }

    /// All colliders, in grain order.
    pub(crate) fn colliders(&self) -> &[ColliderHandle] {
        &self.colliders
    }

    /// Whether grain `i` is dynamic.
    pub(crate) fn is_dynamic(&self, i: usize) -> bool {
        self.dynamic[i]
    }

    /// The dynamic flags, in grain order.
    pub(crate) fn dynamic_flags(&self) -> &[bool] {
        &self.dynamic
    }

    /// Records grain `i`'s body type; a switch resets its cached speed.
    pub(crate) fn set_dynamic_flag(&mut self, i: usize, on: bool) {
        self.dynamic[i] = on;
        self.speeds_m_per_s[i] = 0.0;
    }

    /// Number of dynamic grains.
    pub(crate) fn dynamic_count(&self) -> usize {
        self.dynamic.iter().filter(|d| **d).count()
    }

    /// Whether grain `i`'s collider is enabled.
    pub(crate) fn is_enabled(&self, i: usize) -> bool {
        self.enabled[i]
    }

    /// Records whether grain `i`'s collider is enabled.
    pub(crate) fn set_enabled_flag(&mut self, i: usize, on: bool) {
        self.enabled[i] = on;
    }

    /// Number of grains with an enabled collider.
    pub(crate) fn enabled_count(&self) -> usize {
        self.enabled.iter().filter(|e| **e).count()
    }

    /// Centres, world metres.
    pub(crate) fn centers_m(&self) -> &[[f32; 3]] {
        &self.centers_m
    }

    /// Speeds, m/s.
    pub(crate) fn speeds_m_per_s(&self) -> &[f32] {
        &self.speeds_m_per_s
    }

    /// Albedo multipliers.
    pub(crate) fn albedo(&self) -> &[f32] {
        &self.albedo
    }

    /// The loose-sand flags, in grain order.
    pub(crate) fn loose_flags(&self) -> &[bool] {
        &self.loose
    }

    /// Number of grains in loose sand.
    pub(crate) fn loose_count(&self) -> usize {
        self.loose_count
    }

    /// Marks grain `i` pressed (no longer loose); returns whether it was loose.
    #[cfg(test)]
    pub(crate) fn press(&mut self, i: usize) -> bool {
        let was = std::mem::replace(&mut self.loose[i], false);
        self.loose_count -= usize::from(was);
        was
    }

    /// Marks pressed every loose grain whose centre satisfies `at(center)`; returns how many.
    pub(crate) fn press_where(&mut self, mut at: impl FnMut(&[f32; 3]) -> bool) -> usize {
        let mut n = 0;
        for (l, c) in self.loose.iter_mut().zip(&self.centers_m) {
            if *l && at(c) {
                *l = false;
                n += 1;
            }
        }
        self.loose_count -= n;
        n
    }

    /// Replaces the loose-sand flags (a snapshot's). The length must match (the caller
    /// checks).
    pub(crate) fn replace_loose(&mut self, loose: Vec<bool>) {
        debug_assert_eq!(loose.len(), self.len());
        self.loose_count = loose.iter().filter(|l| **l).count();
        self.loose = loose;
    }

    /// Records grain `i`'s state read back from its body.
    pub(crate) fn set_state(&mut self, i: usize, center_m: [f32; 3], speed_m_per_s: f32) {
        self.centers_m[i] = center_m;
        self.speeds_m_per_s[i] = speed_m_per_s;
    }

    /// Replaces the handles and dynamic flags (a snapshot's), keeping centres and albedo until
    /// [`Grains::set_state`] refreshes them. The lengths must match (the caller checks).
    pub(crate) fn replace_handles(
        &mut self,
        bodies: Vec<RigidBodyHandle>,
        colliders: Vec<ColliderHandle>,
        dynamic: Vec<bool>,
    ) {
        debug_assert_eq!(bodies.len(), self.len());
        self.bodies = bodies;
        self.colliders = colliders;
        self.dynamic = dynamic;
    }

    /// Keeps the grains for which `keep(i)` holds, in order; returns how many were dropped.
    pub(crate) fn retain(&mut self, mut keep: impl FnMut(usize) -> bool) -> usize {
        let kept: Vec<usize> = (0..self.len()).filter(|&i| keep(i)).collect();
        let dropped = self.len() - kept.len();
        fn pick<T: Copy>(v: &mut Vec<T>, kept: &[usize]) {
            *v = kept.iter().map(|&i| v[i]).collect();
        }
        pick(&mut self.bodies, &kept);
        pick(&mut self.colliders, &kept);
        pick(&mut self.dynamic, &kept);
        pick(&mut self.enabled, &kept);
        pick(&mut self.centers_m, &kept);
        pick(&mut self.speeds_m_per_s, &kept);
        pick(&mut self.albedo, &kept);
        pick(&mut self.loose, &kept);
        self.loose_count = self.loose.iter().filter(|l| **l).count();
        dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::prelude::*;

    #[test]
    fn retain_keeps_every_column_aligned() {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut g = Grains::with_capacity(4);
        for i in 0..4 {
            let body = bodies.insert(RigidBodyBuilder::dynamic());
            let collider =
                colliders.insert_with_parent(ColliderBuilder::ball(0.001), body, &mut bodies);
            g.push(NewGrain {
                body,
                collider,
                center_m: [i as f32, 0.0, 0.0],
                albedo: i as f32,
                loose: i % 2 == 1,
            });
        }
        g.set_dynamic_flag(2, false);
        let dropped = g.retain(|i| i != 1);
        assert_eq!(dropped, 1);
        assert_eq!(g.len(), 3);
        assert!(g.centers_m()[1][0] > 1.5, "grain 2 moved to slot 1");
        assert!(
            g.albedo()
                .iter()
                .zip([0.0, 2.0, 3.0])
                .all(|(a, b)| (a - b).abs() < 1e-6)
        );
        assert!(!g.is_dynamic(1) && g.is_dynamic(2));
        assert_eq!(g.loose_flags(), &[false, false, true]);
        assert_eq!(g.loose_count(), 1);
        assert!(g.press(2) && !g.press(2));
        assert_eq!(g.loose_count(), 0);
        assert_eq!(g.colliders().len(), 3);
    }
}
