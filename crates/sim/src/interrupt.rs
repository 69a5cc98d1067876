//! Stopping runs from outside: a caller that must end its computations early (the Python
//! package when Ctrl-C arrives) holds an [`Interrupt`]; while one is held, every [`simulate`]
//! of the process ends with [`Error::Interrupted`] at its next check (at its start and every
//! [`CHECK_EVERY`] steps), and a new one ends before its first step. Nothing stops otherwise:
//! with no hold, the check is one relaxed atomic load.
//!
//! [`simulate`]: crate::simulate
//! [`Error::Interrupted`]: crate::Error::Interrupted

use std::sync::atomic::{AtomicUsize, Ordering};

/// Steps between two checks of a running simulation (about 64 ms of simulated time at the
/// default step; microseconds to a few milliseconds of wall time).
pub const CHECK_EVERY: u64 = 64;

/// The number of holds in force.
static HOLDS: AtomicUsize = AtomicUsize::new(0);

/// A request that every simulation of the process stop, in force until it is dropped.
#[derive(Debug)]
#[must_use = "the request ends when the Interrupt is dropped"]
pub struct Interrupt(());

impl Interrupt {
    /// Requests that every simulation stop, from now until the returned value is dropped.
    pub fn hold() -> Self {
        HOLDS.fetch_add(1, Ordering::SeqCst);
        Interrupt(())
    }
}

impl Drop for Interrupt {
    fn drop(&mut self) {
        HOLDS.fetch_sub(1, Ordering::SeqCst);
    }
}

/// `true` while an [`Interrupt`] is held.
#[must_use]
pub fn requested() -> bool {
    HOLDS.load(Ordering::Relaxed) > 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_is_in_force_until_every_hold_is_dropped() {
        // Other tests of this binary never hold one, so the count starts at zero.
        assert!(!requested());
        let a = Interrupt::hold();
        let b = Interrupt::hold();
        assert!(requested());
        drop(a);
        assert!(requested());
        drop(b);
        assert!(!requested());
    }
}
