//! A stop request shared between a signal handler (set by the caller) and the [`crate::Limited`] decorator.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A cheap, cloneable stop flag. The binary's Ctrl-C handler calls [`StopFlag::request_stop`];
/// [`crate::Limited`] checks it before every step and then holds or relaxes the arm.
/// This crate installs no signal handler.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A new, lowered flag.
    pub fn new() -> Self {
        Self::default()
    }

    /// Raise the flag (safe to call from a signal handler: one atomic store).
    pub fn request_stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was requested.
    pub fn is_stop_requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// Lower the flag again, e.g. after the operator confirmed a restart.
    pub fn clear(&self) {
        self.0.store(false, Ordering::SeqCst);
    }

    /// The shared atomic, for handler crates that want an `Arc<AtomicBool>`.
    pub fn handle(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_the_flag() {
        let a = StopFlag::new();
        let b = a.clone();
        assert!(!b.is_stop_requested());
        a.request_stop();
        assert!(b.is_stop_requested());
        b.clear();
        assert!(!a.handle().load(Ordering::SeqCst));
    }
}
