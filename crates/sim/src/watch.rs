//! Watching a run from another thread: how far it has got, and a way to stop it (a stop request or a wall-clock
//! deadline). An interactive front end (`armctl studio`) hands one [`Watch`] to each run so that a newer request can
//! stop an older one and a runaway parameter set cannot hold a worker for long; batch runs pass none and pay
//! nothing.
//!
//! The engine looks at the watch once per accepted integrator step (and per recorded sample of a fixed-step run):
//! one relaxed atomic load and one store, and a clock read every [`CLOCK_EVERY`] looks.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// The engine reads the clock for the deadline once per this many looks at the watch.
pub const CLOCK_EVERY: u32 = 64;

/// Why a watched run stopped early.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// [`Watch::stop`] was called (a newer request replaced this one, or the user pressed stop).
    Requested,
    /// The wall-clock deadline passed.
    Deadline,
}

/// Progress and stop controls of one run, shared between the running thread and its owner.
#[derive(Debug)]
pub struct Watch {
    stop: AtomicBool,
    /// The simulated time reached (s), as `f64` bits.
    reached: AtomicU64,
    deadline: Option<Instant>,
}

impl Default for Watch {
    fn default() -> Self {
        Self::new(None)
    }
}

impl Watch {
    /// A watch with an optional wall-clock deadline.
    pub fn new(deadline: Option<Instant>) -> Self {
        Self {
            stop: AtomicBool::new(false),
            reached: AtomicU64::new(0f64.to_bits()),
            deadline,
        }
    }

    /// Asks the run to stop at its next look at the watch (it then returns [`crate::SimError::Stopped`]).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Whether a stop was asked for.
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The simulated time the run has reached (s).
    pub fn reached(&self) -> f64 {
        f64::from_bits(self.reached.load(Ordering::Relaxed))
    }

    /// Records that the run reached `t` and says whether it must stop: `Some(reason)` on a stop request, or, when
    /// `clock` is true, a deadline in the past.
    pub fn look(&self, t: f64, clock: bool) -> Option<StopReason> {
        self.reached.store(t.to_bits(), Ordering::Relaxed);
        if self.stop.load(Ordering::Relaxed) {
            return Some(StopReason::Requested);
        }
        match self.deadline {
            Some(d) if clock && Instant::now() >= d => Some(StopReason::Deadline),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_watch_reports_progress_requests_and_deadlines() {
        let w = Watch::default();
        assert_eq!(w.look(0.25, true), None);
        assert_eq!(w.reached(), 0.25);
        w.stop();
        assert!(w.stop_requested());
        assert_eq!(w.look(0.5, false), Some(StopReason::Requested));
        let past = Watch::new(Some(Instant::now() - Duration::from_millis(1)));
        assert_eq!(
            past.look(1.0, false),
            None,
            "the clock is read only when asked"
        );
        assert_eq!(past.look(1.0, true), Some(StopReason::Deadline));
    }
}
