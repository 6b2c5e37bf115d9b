//! The launcher's restart policy for unplanned agent exits, as pure logic: given
//! the `[supervision]` settings and when each battery's agent was restarted
//! before, decide whether an exit gets a new process (and when) or the battery is
//! given up. The launcher shell applies the decision.

use bess_config::{RestartPolicy, SupervisionConfig};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What to do after an agent process exited unplanned.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Start a new process at this instant (after the backoff).
    Restart { at: Instant },
    /// Leave the battery without an agent, and why.
    GiveUp(String),
}

/// Restarts per battery within the sliding window.
pub struct RestartBudget {
    config: SupervisionConfig,
    history: Vec<VecDeque<Instant>>,
}

impl RestartBudget {
    pub fn new(config: SupervisionConfig, batteries: usize) -> RestartBudget {
        RestartBudget {
            config,
            history: vec![VecDeque::new(); batteries],
        }
    }

    pub fn policy(&self) -> RestartPolicy {
        self.config.restart
    }

    /// Battery `i`'s agent exited at `now`; `failed`: by a signal or a non-zero code.
    pub fn decide(&mut self, i: usize, failed: bool, now: Instant) -> Decision {
        let c = &self.config;
        let wanted = match c.restart {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => failed,
            RestartPolicy::Always => true,
        };
        if !wanted {
            return Decision::GiveUp(format!("restart policy {}", c.restart.as_str()));
        }
        let window = Duration::from_secs_f64(c.window_s);
        let h = &mut self.history[i];
        while h.front().is_some_and(|&t| now.duration_since(t) > window) {
            h.pop_front();
        }
        if h.len() >= c.max_restarts as usize {
            return Decision::GiveUp(format!(
                "{} restarts within {} s already (supervision.max_restarts)",
                h.len(),
                c.window_s
            ));
        }
        h.push_back(now);
        Decision::Restart {
            at: now + Duration::from_secs_f64(c.backoff_ms / 1e3),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budget(restart: RestartPolicy, max_restarts: u32) -> RestartBudget {
        RestartBudget::new(
            SupervisionConfig {
                restart,
                max_restarts,
                window_s: 10.0,
                backoff_ms: 250.0,
            },
            2,
        )
    }

    #[test]
    fn never_gives_up_and_on_failure_restarts_only_failures() {
        let now = Instant::now();
        assert!(matches!(
            budget(RestartPolicy::Never, 5).decide(0, true, now),
            Decision::GiveUp(_)
        ));
        let mut b = budget(RestartPolicy::OnFailure, 5);
        assert!(matches!(b.decide(0, false, now), Decision::GiveUp(_)));
        assert_eq!(
            b.decide(0, true, now),
            Decision::Restart {
                at: now + Duration::from_millis(250)
            }
        );
        let mut a = budget(RestartPolicy::Always, 5);
        assert!(matches!(a.decide(1, false, now), Decision::Restart { .. }));
    }

    #[test]
    fn the_limit_counts_restarts_inside_the_window_per_battery() {
        let t0 = Instant::now();
        let mut b = budget(RestartPolicy::OnFailure, 2);
        assert!(matches!(b.decide(0, true, t0), Decision::Restart { .. }));
        assert!(matches!(
            b.decide(0, true, t0 + Duration::from_secs(1)),
            Decision::Restart { .. }
        ));
        // A third within 10 s: given up; the other battery has its own budget.
        assert!(matches!(
            b.decide(0, true, t0 + Duration::from_secs(2)),
            Decision::GiveUp(_)
        ));
        assert!(matches!(
            b.decide(1, true, t0 + Duration::from_secs(2)),
            Decision::Restart { .. }
        ));
        // Once the first restart has left the window, there is room again.
        assert!(matches!(
            b.decide(0, true, t0 + Duration::from_secs(11)),
            Decision::Restart { .. }
        ));
    }
}
