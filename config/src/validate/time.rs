//! The time base: horizon, integration step and real-time tick rate.

use super::Problems;
use crate::schema::TimeConfig;

/// Horizon, step and tick rate are finite and positive, the step fits in the
/// horizon, and the run has at most 1e9 ticks.
pub(super) fn check_time(p: &mut Problems, time: &TimeConfig) {
    p.finite_positive("time.horizon", time.horizon);
    p.finite_positive("time.step", time.step);
    p.finite_positive("time.tick_rate_hz", time.tick_rate_hz);
    if time.step > time.horizon {
        p.add("time.step", time.step, "must not exceed time.horizon");
    }
    if time.horizon.is_finite() && time.step > 0.0 && time.horizon / time.step > 1e9 {
        p.add(
            "time.step",
            time.step,
            "gives more than 1e9 ticks over the horizon",
        );
    }
}
