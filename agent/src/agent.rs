//! One battery agent: two estimators, the trigger protocol and the allocation,
//! as one pure step function (state, measurement, received messages) →
//! (new state, messages to send, power setpoint).

use crate::allocation::allocate;
use crate::config::AgentConfig;
use crate::estimator::{AverageEstimator, EstimatorStats, EstimatorTelemetry, Law};
use crate::message::{AgentEvent, EdgeMessage, Estimator, LinkChange};
use bess_config::TriggerMode;

/// The plant's measurement of this battery at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// E_i(t_k).
    pub soc: f64,
    /// D_i(t_k).
    pub load: f64,
    /// Whether the battery's bus is connected to the network.
    pub connected: bool,
    /// Node baseline leader only: the network average load D_a(t_k); else 0.
    pub average_load: f64,
}

/// Everything an agent consumes at one tick.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    pub tick: u64,
    /// Simulated time of the tick (tick·step).
    pub time: f64,
    pub measurement: Measurement,
    /// Link changes that take effect at this tick.
    pub links: &'a [LinkChange],
    /// Messages delivered for this tick (sent at earlier ticks), in any order.
    pub inbox: &'a [EdgeMessage],
}

/// The agent's decision for the tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// P_i, eq. (Pcal).
    pub power: f64,
    /// P̂_a,i(t_k).
    pub power_estimate: f64,
    /// Ê_a,i(t_k).
    pub soc_estimate: f64,
}

/// Everything an agent produces at one tick. Reused across ticks (cleared by
/// [`Agent::step`]) so the real-time path does not allocate.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    pub setpoint: Setpoint,
    /// Messages to deliver to neighbours at the next tick.
    pub messages: Vec<EdgeMessage>,
    pub events: Vec<AgentEvent>,
    /// Per estimator (index [`Estimator::index`]).
    pub telemetry: [EstimatorTelemetry; 2],
}

/// One battery agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub config: AgentConfig,
    estimators: [AverageEstimator; 2],
    inbox: Vec<EdgeMessage>,
}

impl Agent {
    pub fn new(config: AgentConfig) -> Agent {
        let (power_law, soc_law) = match config.shared.mode {
            TriggerMode::Node if config.is_leader => (Law::Leader, Law::Proportional),
            TriggerMode::Node => (Law::Follower, Law::Proportional),
            _ => (Law::Ppc, Law::Ppc),
        };
        let estimators = [
            AverageEstimator::new(config.power, power_law, &config.neighbours),
            AverageEstimator::new(config.soc, soc_law, &config.neighbours),
        ];
        Agent {
            config,
            estimators,
            inbox: Vec::new(),
        }
    }

    pub fn id(&self) -> u32 {
        self.config.id
    }

    pub fn estimator(&self, e: Estimator) -> &AverageEstimator {
        &self.estimators[e.index()]
    }

    pub fn stats(&self) -> [EstimatorStats; 2] {
        [self.estimators[0].stats, self.estimators[1].stats]
    }

    /// One tick. Deterministic: the inbox is processed in canonical order, so the
    /// result does not depend on the order messages arrived in.
    pub fn step(&mut self, input: &StepInput, out: &mut StepOutput) {
        out.messages.clear();
        out.events.clear();
        for &change in input.links {
            for e in &mut self.estimators {
                e.link(change, &mut out.events);
            }
        }
        self.inbox.clear();
        self.inbox.extend_from_slice(input.inbox);
        self.inbox.sort_by(|a, b| {
            a.order_key()
                .partial_cmp(&b.order_key())
                .unwrap_or(std::cmp::Ordering::Equal)
        });

        let m = input.measurement;
        let me = self.config.id;
        let sh = self.config.shared;
        let signals = [(m.load, m.average_load), (m.soc, 0.0)];
        for (k, est) in self.estimators.iter_mut().enumerate() {
            let (x, fed) = signals[k];
            out.telemetry[k] = est.exchange(
                me,
                input.tick,
                input.time,
                x,
                fed,
                &self.inbox,
                &sh,
                &mut out.messages,
                &mut out.events,
            );
        }
        let power_estimate = out.telemetry[0].estimate;
        let soc_estimate = out.telemetry[1].estimate;
        out.setpoint = Setpoint {
            power: allocate(
                self.config.allocation,
                self.config.soc_floor,
                self.config.epsilon,
                m.soc,
                m.load,
                power_estimate,
                soc_estimate,
            ),
            power_estimate,
            soc_estimate,
        };
        for (k, est) in self.estimators.iter_mut().enumerate() {
            est.integrate(input.time, sh.dt, signals[k].0, &mut out.events);
        }
    }
}
