//! The processes' run-time settings: `[realtime]` (SCHED_FIFO priority, the
//! plant's artificial compute spikes) and `[supervision]` (restart window and
//! backoff).

use super::Problems;
use crate::schema::{RealtimeConfig, SupervisionConfig, TimeConfig};

/// `realtime.fifo_priority` leaves room for the agents one below the plant.
pub(super) fn check_fifo_priority(p: &mut Problems, realtime: &RealtimeConfig) {
    if let Some(prio) = realtime.fifo_priority {
        p.check(
            (2..=99).contains(&prio),
            "realtime.fifo_priority",
            prio as f64,
            "SCHED_FIFO priority must lie in 2..=99 (agents run one below)",
        );
    }
}

/// The restart window is a positive time and the backoff at most a minute.
pub(super) fn check_supervision(p: &mut Problems, sup: &SupervisionConfig) {
    p.check(
        sup.window_s.is_finite() && sup.window_s > 0.0,
        "supervision.window_s",
        sup.window_s,
        "the restart window must be a positive number of seconds",
    );
    p.check(
        sup.backoff_ms.is_finite() && (0.0..=60_000.0).contains(&sup.backoff_ms),
        "supervision.backoff_ms",
        sup.backoff_ms,
        "the restart backoff lies in 0..=60 000 ms",
    );
}

/// Each `[[realtime.plant_spike]]` lasts (0, 10 000] ms and falls within the run.
pub(super) fn check_plant_spikes(p: &mut Problems, realtime: &RealtimeConfig, time: &TimeConfig) {
    for (k, spike) in realtime.plant_spikes.iter().enumerate() {
        let f = |x: &str| format!("realtime.plant_spike[{k}].{x}");
        p.check(
            spike.ms.is_finite() && spike.ms > 0.0 && spike.ms <= 10_000.0,
            &f("ms"),
            spike.ms,
            "a compute spike lasts more than 0 and at most 10 000 ms",
        );
        p.check(
            spike.tick < time.ticks(),
            &f("tick"),
            spike.tick as f64,
            "the spike must fall within the run's ticks",
        );
    }
}
