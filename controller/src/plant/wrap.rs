//! Adding behaviour to a plant without forwarding its interface by hand.
//!
//! A wrapper (stop on request, collect the robot's frames, record ground truth) is a set of
//! [`PlantHooks`]; [`Wrapped`] pairs them with the plant and implements [`Camera`], [`Arm`],
//! [`Clock`], [`Plant`] and, when the plant is simulated, [`Simulation`] once, calling the
//! hooks at the points where wrappers act. Every hook defaults to doing nothing.

use super::{
    Arm, Camera, CameraFrame, Clock, Plant, PlantError, PlantWallTimes, Simulation, VelocityCommand,
};

/// What a wrapper adds to the plant `P` it wraps.
pub trait PlantHooks<P: ?Sized> {
    /// Before every call that reads a frame, moves the arm, waits or settles; an error
    /// refuses the call. (`stop` and the readings of the tool's pose are never refused.)
    fn before_call(&mut self, _plant: &mut P) -> Result<(), PlantError> {
        Ok(())
    }
    /// After the plant returned `frame` from [`Camera::latest_frame`].
    fn after_frame(&mut self, _plant: &mut P, _frame: &CameraFrame) -> Result<(), PlantError> {
        Ok(())
    }
    /// After the arm was stopped ([`Arm::stop`]): an action, or the loop's observation, ends.
    fn after_stop(&mut self, _plant: &mut P) -> Result<(), PlantError> {
        Ok(())
    }
    /// After the simulation settled ([`Simulation::settle`]; simulated plants only).
    fn after_settle(&mut self, _plant: &mut P) -> Result<(), PlantError> {
        Ok(())
    }
}

/// A plant with hooks.
#[derive(Debug)]
pub struct Wrapped<P, H> {
    plant: P,
    hooks: H,
}

impl<P: Plant, H: PlantHooks<P>> Wrapped<P, H> {
    /// Wraps `plant` with `hooks`.
    pub fn new(plant: P, hooks: H) -> Self {
        Self { plant, hooks }
    }

    /// The wrapped plant.
    pub fn inner(&self) -> &P {
        &self.plant
    }

    /// The hooks (what the wrapper has recorded).
    pub fn hooks(&self) -> &H {
        &self.hooks
    }

    /// Unwraps the plant and the hooks.
    pub fn into_parts(self) -> (P, H) {
        (self.plant, self.hooks)
    }
}

impl<P: Plant, H: PlantHooks<P>> Camera for Wrapped<P, H> {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        self.hooks.before_call(&mut self.plant)?;
        let frame = self.plant.latest_frame()?;
        self.hooks.after_frame(&mut self.plant, &frame)?;
        Ok(frame)
    }
}

impl<P: Plant, H: PlantHooks<P>> Arm for Wrapped<P, H> {
    fn tool_height_m(&mut self) -> Result<f64, PlantError> {
        self.plant.tool_height_m()
    }
    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError> {
        self.plant.tool_yaw_rad()
    }
    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError> {
        self.hooks.before_call(&mut self.plant)?;
        self.plant.send_velocity(command)
    }
    fn stop(&mut self) -> Result<(), PlantError> {
        self.plant.stop()?;
        self.hooks.after_stop(&mut self.plant)
    }
    fn go_home(&mut self) -> Result<(), PlantError> {
        self.hooks.before_call(&mut self.plant)?;
        self.plant.go_home()
    }
}

impl<P: Plant, H: PlantHooks<P>> Clock for Wrapped<P, H> {
    fn now_s(&self) -> f64 {
        self.plant.now_s()
    }
    fn wait_control_period(&mut self) -> Result<(), PlantError> {
        self.hooks.before_call(&mut self.plant)?;
        self.plant.wait_control_period()
    }
}

impl<P: Plant, H: PlantHooks<P>> Simulation for Wrapped<P, H> {
    fn settle(&mut self) -> Result<(), PlantError> {
        self.hooks.before_call(&mut self.plant)?;
        self.plant
            .simulation_mut()
            .ok_or(PlantError::NotSimulated { what: "settle" })?
            .settle()?;
        self.hooks.after_settle(&mut self.plant)
    }
    fn wall_times(&self) -> Option<PlantWallTimes> {
        self.plant.simulation().and_then(|s| s.wall_times())
    }
}

impl<P: Plant, H: PlantHooks<P>> Plant for Wrapped<P, H> {
    fn simulation(&self) -> Option<&dyn Simulation> {
        self.plant
            .simulation()
            .is_some()
            .then_some(self as &dyn Simulation)
    }
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        if self.plant.simulation().is_some() {
            Some(self)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::fake::{FakePlant, FakePlantConfig};

    /// Counts the hook calls.
    #[derive(Debug, Default)]
    struct Counts {
        before: usize,
        frames: usize,
        stops: usize,
        settles: usize,
    }

    impl PlantHooks<FakePlant> for Counts {
        fn before_call(&mut self, _: &mut FakePlant) -> Result<(), PlantError> {
            self.before += 1;
            Ok(())
        }
        fn after_frame(&mut self, _: &mut FakePlant, _: &CameraFrame) -> Result<(), PlantError> {
            self.frames += 1;
            Ok(())
        }
        fn after_stop(&mut self, _: &mut FakePlant) -> Result<(), PlantError> {
            self.stops += 1;
            Ok(())
        }
        fn after_settle(&mut self, _: &mut FakePlant) -> Result<(), PlantError> {
            self.settles += 1;
            Ok(())
        }
    }

    fn fake(simulated: bool) -> FakePlant {
        let mut config = FakePlantConfig::new(image::RgbImage::new(64, 48), [32.0, 24.0]);
        config.simulated = simulated;
        FakePlant::new(config)
    }

    #[test]
    fn every_hook_runs_where_it_says() {
        let mut p = Wrapped::new(fake(true), Counts::default());
        p.wait_control_period().expect("waits");
        p.latest_frame().expect("a frame");
        p.send_velocity(VelocityCommand::ZERO).expect("a command");
        p.stop().expect("stops");
        p.simulation_mut()
            .expect("the fake is simulated")
            .settle()
            .expect("settles");
        p.tool_height_m().expect("a height");
        let c = p.hooks();
        assert_eq!((c.before, c.frames, c.stops, c.settles), (4, 1, 1, 1));
    }

    #[test]
    fn a_wrapped_hardware_plant_has_no_simulation() {
        let mut p = Wrapped::new(fake(false), Counts::default());
        assert!(p.simulation().is_none());
        assert!(p.simulation_mut().is_none());
        let err = Simulation::settle(&mut p).expect_err("nothing to settle");
        assert!(matches!(err, PlantError::NotSimulated { .. }), "{err}");
    }
}
