//! Bounds and progress of the simulator's long loops (settling a bed, a scripted action,
//! letting sand come to rest): each is bounded in simulated time by its caller, and in
//! memory here, so that no material, however extreme but in range, makes a set-up run away;
//! and each reports its progress to a hook the application may set.
//!
//! Memory: the process's resident set is read every [`CHECK_EVERY`] of wall time (on Linux,
//! `/proc/self/statm`; a large bed's step may take a second); past [`memory_limit_bytes`] the loop stops with
//! [`SimError::Unbounded`], naming what did not settle.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::error::SimError;

/// Environment variable: the resident-memory bound, GiB (default: half this machine's
/// memory, 8 GiB where it cannot be read).
pub const ENV_MEMORY_GIB: &str = "SANDSERVO_SIM_MEMORY_GIB";

/// How often (wall time) the bound is checked.
pub const CHECK_EVERY: Duration = Duration::from_millis(250);

/// How often progress is reported at most.
pub const REPORT_EVERY: Duration = Duration::from_secs(5);

/// Where a long loop stands.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// What the loop does (`settling the bed`, ...).
    pub phase: &'static str,
    /// Grains in the world.
    pub grains: usize,
    /// Simulated time spent in the loop, s.
    pub done_s: f64,
    /// Its bound, s.
    pub of_s: f64,
    /// The process's resident memory, bytes (when it can be read).
    pub resident_bytes: Option<u64>,
    /// Wall time since the loop started.
    pub wall: Duration,
}

type Hook = Box<dyn Fn(&Progress) + Send + Sync>;

static HOOK: OnceLock<Hook> = OnceLock::new();

/// Sets the progress hook (once per process; later calls are refused with `false`): it is
/// called at most every [`REPORT_EVERY`] by each long loop that has run longer than that.
pub fn set_progress_hook(hook: impl Fn(&Progress) + Send + Sync + 'static) -> bool {
    HOOK.set(Box::new(hook)).is_ok()
}

/// The process's resident memory, bytes (`None` where it cannot be read).
pub fn resident_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = text.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// The resident-memory bound (module doc), bytes; an unreadable or non-positive
/// [`ENV_MEMORY_GIB`] is refused.
pub fn memory_limit_bytes() -> Result<u64, SimError> {
    const GIB: f64 = 1024.0 * 1024.0 * 1024.0;
    if let Ok(text) = std::env::var(ENV_MEMORY_GIB) {
        let gib: f64 = text.trim().parse().map_err(|_| SimError::InvalidConfig {
            field: ENV_MEMORY_GIB.into(),
            reason: format!("`{text}` is not a number of GiB"),
        })?;
        if !(gib.is_finite() && gib > 0.0) {
            return Err(SimError::InvalidConfig {
                field: ENV_MEMORY_GIB.into(),
                reason: format!("{gib} GiB: want a positive number"),
            });
        }
        return Ok((gib * GIB) as u64);
    }
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
    });
    Ok(total_kib.map_or(8 * 1024 * 1024 * 1024, |kib| kib * 1024 / 2))
}

/// One long loop's watch: call [`Self::check`] every step.
#[derive(Debug)]
pub(crate) struct Watch {
    phase: &'static str,
    of_s: f64,
    last_check: Instant,
    started: Instant,
    last_report: Instant,
    limit_bytes: Option<u64>,
}

impl Watch {
    /// Starts watching a loop of `phase`, bounded by `of_s` simulated seconds.
    pub(crate) fn new(phase: &'static str, of_s: f64) -> Self {
        let now = Instant::now();
        Self {
            phase,
            of_s,
            // The first step is checked: a loop shorter than the period is checked once.
            last_check: now.checked_sub(CHECK_EVERY).unwrap_or(now),
            started: now,
            last_report: now,
            limit_bytes: None,
        }
    }

    /// After a step: every [`CHECK_EVERY`] checks the memory bound, and reports.
    pub(crate) fn check(&mut self, grains: usize, done_s: f64) -> Result<(), SimError> {
        if self.last_check.elapsed() < CHECK_EVERY {
            return Ok(());
        }
        self.last_check = Instant::now();
        let limit = match self.limit_bytes {
            Some(l) => l,
            None => {
                let l = memory_limit_bytes()?;
                self.limit_bytes = Some(l);
                l
            }
        };
        let resident = resident_bytes();
        if let Some(r) = resident
            && r > limit
        {
            return Err(SimError::Unbounded {
                phase: self.phase,
                grains,
                done_s,
                of_s: self.of_s,
                resident_gib: r as f64 / f64::from(1u32 << 30),
                limit_gib: limit as f64 / f64::from(1u32 << 30),
            });
        }
        if self.last_report.elapsed() >= REPORT_EVERY
            && let Some(hook) = HOOK.get()
        {
            self.last_report = Instant::now();
            hook(&Progress {
                phase: self.phase,
                grains,
                done_s,
                of_s: self.of_s,
                resident_bytes: resident,
                wall: self.started.elapsed(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resident_memory_is_read_and_the_limit_is_positive() {
        let r = resident_bytes().expect("/proc/self/statm on Linux");
        assert!(r > 1 << 20, "{r} bytes");
        assert!(memory_limit_bytes().expect("limit") > 1 << 28);
    }

    #[test]
    fn a_loop_over_the_memory_bound_stops_and_names_its_phase() {
        let mut watch = Watch::new("settling the bed", 2.0);
        // A bound below what the test process already holds.
        watch.limit_bytes = Some(1);
        let msg = watch.check(25_000, 0.5).expect_err("stopped").to_string();
        assert!(
            msg.contains("settling the bed") && msg.contains("25000"),
            "{msg}"
        );
    }
}
