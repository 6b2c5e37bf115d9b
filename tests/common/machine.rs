//! Who uses the two cores while a test runs. A test binary's tests run side by side;
//! a test that judges real-time figures (late setpoints, lateness, stop times, final
//! SoC after a wall-clock restart) takes the machine [`alone`], so that it judges the
//! runtime and not its neighbour tests. A test whose result does not depend on timing
//! (lockstep, bad input) takes a [`shared`] place and runs beside the others like it.

use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

static MACHINE: RwLock<()> = RwLock::new(());

/// No other test of this binary that takes the machine ([`alone`] or [`shared`])
/// runs until the guard is dropped.
pub fn alone() -> RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|p| p.into_inner())
}

/// Runs beside other shared tests, never beside one that is [`alone`].
pub fn shared() -> RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|p| p.into_inner())
}
