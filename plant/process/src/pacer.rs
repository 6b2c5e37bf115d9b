//! What sets the pace of the plant's ticks: in realtime the tick clock on
//! absolute deadlines ([`Pacer`]: overrun policy, lateness), in a recorded
//! lockstep run the recorder's back-pressure ([`RecorderPace`]).

use super::ports::Ports;
use anyhow::{anyhow, Result};
use bess_bus::PlantTickMsg;
use bess_config::ValidScenario;
use bess_run::process::clock;
use bess_run::OverrunPolicy;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// The realtime tick clock: tick k ends at the absolute deadline `start + (k + 1)
/// · period` (moved on after an overrun under [`OverrunPolicy::Skip`]).
pub(super) struct Pacer {
    period_ns: u64,
    policy: OverrunPolicy,
    /// When the ticks started (CLOCK_MONOTONIC ns).
    start_ns: u64,
    deadline: u64,
    woke_at: u64,
    /// The scenario's artificial compute spikes: tick → ms.
    spikes: HashMap<u64, f64>,
}

impl Pacer {
    /// Starts the clock now.
    pub fn start(v: &ValidScenario, policy: OverrunPolicy) -> Pacer {
        let period_ns = (1e9 / v.scenario.time.tick_rate_hz).round() as u64;
        let spikes = v
            .scenario
            .realtime
            .plant_spikes
            .iter()
            .map(|s| (s.tick, s.ms))
            .collect();
        let start_ns = bess_run::monotonic_ns();
        Pacer {
            period_ns,
            policy,
            start_ns,
            deadline: start_ns,
            woke_at: start_ns,
            spikes,
        }
    }

    /// Seconds since the clock started.
    pub fn wall_s(&self) -> f64 {
        (bess_run::monotonic_ns() - self.start_ns) as f64 / 1e9
    }

    /// Ends tick `k`: sleeps until its deadline and writes into `tick` what it
    /// cost, per tick, as OPAL-RT's monitor shows them: compute time since the
    /// last wake-up, idle time left before the deadline, and lateness.
    pub fn sleep_to_deadline(&mut self, k: u64, tick: &mut PlantTickMsg) {
        if let Some(ms) = self.spikes.get(&k) {
            // An artificial compute spike (timing tests of the overrun policy).
            let until = clock::monotonic_ns() + (ms * 1e6) as u64;
            while bess_run::monotonic_ns() < until {
                std::hint::spin_loop();
            }
        }
        self.deadline += self.period_ns;
        let before_sleep = bess_run::monotonic_ns();
        tick.compute_ns = before_sleep.saturating_sub(self.woke_at);
        tick.idle_ns = self.deadline.saturating_sub(before_sleep);
        clock::sleep_until(self.deadline);
        self.woke_at = bess_run::monotonic_ns();
        let late_ns = self.woke_at.saturating_sub(self.deadline);
        tick.deadline_ns = self.deadline;
        tick.lateness_ns = late_ns;
        if late_ns > self.period_ns {
            let periods = late_ns / self.period_ns;
            tick.overrun_periods = periods;
            if self.policy == OverrunPolicy::Skip {
                self.deadline += periods * self.period_ns;
            }
        }
    }
}

/// Lockstep runs as fast as the agents answer, far above the rate the queues are
/// sized for; a recorder the host stalls would then lose samples. So a recorded
/// lockstep plant keeps at most `MAX_LAG` ticks ahead of the last tick the recorder
/// logged: a stall slows the run instead of thinning its record. Realtime never
/// waits (the recorder's queues hold a 250 ms stall at the real rate).
pub(super) struct RecorderPace {
    recorded: Option<u64>,
    gave_up: bool,
}

impl RecorderPace {
    /// Well inside every queue at the scenario rate (≥ 1024 samples per pair).
    const MAX_LAG: u64 = 256;
    /// A recorder silent this long is dead or hung: stop waiting (the launcher
    /// decides what its death means).
    const PATIENCE: Duration = Duration::from_secs(2);

    /// `waits`: a recorder logs a lockstep run.
    pub fn new(waits: bool) -> RecorderPace {
        RecorderPace {
            recorded: None,
            gave_up: !waits,
        }
    }

    pub fn wait(&mut self, ports: &Ports, k: u64) -> Result<()> {
        if self.gave_up || k < Self::MAX_LAG {
            return Ok(());
        }
        let since = Instant::now();
        loop {
            while let Some(s) = ports
                .recorder_progress
                .receive()
                .map_err(|e| anyhow!("receive: {e:?}"))?
            {
                self.recorded = Some(s.payload().header.tick);
            }
            if self.recorded.is_some_and(|r| r + Self::MAX_LAG >= k) || ports.terminated() {
                return Ok(());
            }
            if since.elapsed() > Self::PATIENCE {
                eprintln!(
                    "bess-plant: the recorder logged nothing for {:?} at tick {k}; no longer waiting for it",
                    Self::PATIENCE
                );
                self.gave_up = true;
                return Ok(());
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}
