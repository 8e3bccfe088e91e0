//! Stopping a run from outside: a [`StopRequest`] that a signal handler (or any thread) sets,
//! and [`Interruptible`], a plant wrapper that turns a request into an immediate stop.
//!
//! Once a stop is requested, the wrapper's next call sends the zero-velocity command first
//! (on the arm, the safety stop), then refuses every motion with [`PlantError::Interrupted`],
//! so the leg in flight ends within one control period and the shaping loop finishes its
//! record with [`crate::shaping::StopRule::Interrupted`].

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::wrap::{PlantHooks, Wrapped};
use super::{Plant, PlantError};

/// A request to stop, shared between whoever asks (a signal handler) and the run. Holds the
/// reason as a number: 0 is "no request"; the CLI stores the signal number.
#[derive(Debug, Clone, Default)]
pub struct StopRequest(Arc<AtomicUsize>);

impl StopRequest {
    /// No stop requested yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Requests a stop for `reason` (non-zero; 0 is ignored).
    pub fn request(&self, reason: usize) {
        if reason != 0 {
            self.0.store(reason, Ordering::SeqCst);
        }
    }

    /// The reason of the request, if one was made.
    pub fn requested(&self) -> Option<usize> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            r => Some(r),
        }
    }

    /// The shared cell, for registering with a signal handler (which stores the reason).
    pub fn cell(&self) -> Arc<AtomicUsize> {
        Arc::clone(&self.0)
    }
}

/// The hooks of [`Interruptible`]: a stop request turns into an immediate stop.
#[derive(Debug)]
pub struct StopOnRequest {
    stop: StopRequest,
    stopped: bool,
}

impl StopOnRequest {
    /// Stops when `stop` is requested.
    pub fn new(stop: StopRequest) -> Self {
        Self {
            stop,
            stopped: false,
        }
    }
}

impl<P: Plant> PlantHooks<P> for StopOnRequest {
    /// `Err(Interrupted)` once a stop is requested, after stopping the arm (once).
    fn before_call(&mut self, plant: &mut P) -> Result<(), PlantError> {
        let Some(reason) = self.stop.requested() else {
            return Ok(());
        };
        if !self.stopped {
            // The zero command first; a failing stop is reported, not hidden, and retried on
            // the next call.
            plant.stop()?;
            self.stopped = true;
        }
        Err(PlantError::Interrupted { reason })
    }
}

/// A plant that stops as soon as its [`StopRequest`] is set.
pub type Interruptible<P> = Wrapped<P, StopOnRequest>;

/// Wraps `plant` so that it stops once `stop` is requested.
pub fn interruptible<P: Plant>(plant: P, stop: StopRequest) -> Interruptible<P> {
    Wrapped::new(plant, StopOnRequest::new(stop))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::fake::{FakePlant, FakePlantConfig};
    use crate::plant::{Arm, Clock, VelocityCommand};

    #[test]
    fn a_request_stops_the_arm_then_refuses_motion() {
        let stop = StopRequest::new();
        let config = FakePlantConfig::new(image::RgbImage::new(64, 48), [32.0, 24.0]);
        let mut p = interruptible(FakePlant::new(config), stop.clone());
        let v = VelocityCommand {
            vx_m_per_s: 0.01,
            ..VelocityCommand::ZERO
        };
        p.send_velocity(v).expect("moves before the request");
        assert!(p.wait_control_period().is_ok());
        stop.request(2);
        let err = p.wait_control_period().expect_err("interrupted");
        assert!(
            matches!(err, PlantError::Interrupted { reason: 2 }),
            "{err}"
        );
        assert!(p.send_velocity(v).is_err(), "no motion after the request");
        assert_eq!(p.inner().current_command(), VelocityCommand::ZERO);
    }
}
