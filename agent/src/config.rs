//! What one agent knows of the scenario: its neighbours, its two estimators'
//! parameters and the trigger mode, derived once from a validated scenario.

use crate::transport::Transport;
use crate::trigger::Threshold;
use bess_config::{
    AllocationRule, CertifiedParams, EstimatorParams, PeerModel, Protocol, SelfRule, TriggerMode,
    TriggerParams, ValidScenario,
};
use thiserror::Error;

use crate::message::Estimator;

#[derive(Debug, Error, PartialEq)]
pub enum AgentConfigError {
    #[error("battery {0} is not in the scenario")]
    UnknownBattery(u32),
}

/// Default safety factor of the `stable` self-trigger cap.
pub const STABLE_SAFETY: f64 = 0.9;
/// Ticks an exchange request may stay unanswered before it is sent again. With the
/// lossless 1-tick delivery of lockstep a reply always comes after 1 tick, so this
/// only acts on lost messages and late peers.
pub const RETRY_TICKS: u64 = 10;

/// Default ξ̄ floor of the `stable` rule.
pub const XI_BAR: f64 = 0.5;

/// Parameters of one estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    pub kind: Estimator,
    pub params: EstimatorParams,
    /// Eq. (10)'s threshold (unused, and NaN, under the certified protocol).
    pub threshold: Threshold,
    pub h_bar: Option<f64>,
    /// The certified protocol's parameters (`None` under every other protocol).
    pub certified: Option<CertifiedParams>,
}

impl EstimatorConfig {
    fn new(
        kind: Estimator,
        params: EstimatorParams,
        t: &TriggerParams,
        certified: Option<CertifiedParams>,
    ) -> Self {
        EstimatorConfig {
            kind,
            params,
            threshold: Threshold {
                c0: t.c0.unwrap_or(f64::NAN),
                c1: t.c1.unwrap_or(f64::NAN),
                alpha: t.alpha.unwrap_or(f64::NAN),
            },
            h_bar: t.h_bar,
            certified,
        }
    }
}

/// Settings shared by both estimators of an agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shared {
    pub mode: TriggerMode,
    /// How `event` mode carries an edge event.
    pub protocol: Protocol,
    /// How an end models the peer's estimate between events when monitoring (10).
    pub peer_model: PeerModel,
    /// Exchange every this many ticks (continuous: 1).
    pub period_ticks: u64,
    pub self_rule: SelfRule,
    pub xi_bar: f64,
    pub stable_safety: f64,
    /// λmax(L) of the scenario graph (known to every agent from the scenario).
    pub lambda_max: f64,
    /// Ticks between sending a reply and both ends switching to the new pair. A
    /// message sent at tick k is applied at k + 1, so 1 is the minimum.
    pub apply_lag: u64,
    /// See [`RETRY_TICKS`].
    pub retry_ticks: u64,
    /// Integration step (time per tick).
    pub dt: f64,
}

/// Everything an agent needs; built by [`AgentConfig::from_scenario`].
#[derive(Debug, Clone, PartialEq)]
pub struct AgentConfig {
    pub id: u32,
    /// Neighbour ids in the scenario graph, ascending.
    pub neighbours: Vec<u32>,
    pub shared: Shared,
    pub power: EstimatorConfig,
    pub soc: EstimatorConfig,
    pub soc_floor: f64,
    /// T of eq. (1) of this battery (the certified SoC prediction uses it).
    pub time_scale: f64,
    pub allocation: AllocationRule,
    pub epsilon: f64,
    /// Node baseline: this agent is fed the network average load.
    pub is_leader: bool,
    /// Lossy-link faults this agent's transport injects into what it sends.
    pub transport: Transport,
}

impl AgentConfig {
    pub fn from_scenario(v: &ValidScenario, id: u32) -> Result<AgentConfig, AgentConfigError> {
        let s = &v.scenario;
        let i = v.index_of(id).ok_or(AgentConfigError::UnknownBattery(id))?;
        let mut neighbours: Vec<u32> = v.graph.neighbours(i).iter().map(|&j| v.ids[j]).collect();
        neighbours.sort_unstable();
        let period_ticks = match s.trigger.mode {
            TriggerMode::Periodic => {
                ((s.trigger.period.unwrap_or(s.time.step) / s.time.step).round() as u64).max(1)
            }
            _ => 1,
        };
        Ok(AgentConfig {
            id,
            neighbours,
            shared: Shared {
                mode: s.trigger.mode,
                protocol: s.protocol().unwrap_or(Protocol::Exchange),
                peer_model: s.trigger.peer_model.unwrap_or_default(),
                period_ticks,
                self_rule: s.trigger.rule.unwrap_or_default(),
                xi_bar: s.trigger.xi_bar.unwrap_or(XI_BAR),
                stable_safety: STABLE_SAFETY,
                lambda_max: v.laplacian_max_eigenvalue,
                apply_lag: 1,
                retry_ticks: RETRY_TICKS,
                dt: s.time.step,
            },
            power: EstimatorConfig::new(
                Estimator::Power,
                s.estimator.power,
                &s.trigger.power,
                v.certified.map(|c| c[0]),
            ),
            soc: EstimatorConfig::new(
                Estimator::Soc,
                s.estimator.soc,
                &s.trigger.soc,
                v.certified.map(|c| c[1]),
            ),
            soc_floor: s.soc_floor,
            time_scale: s.batteries[i].time_scale,
            allocation: s.allocation.rule,
            epsilon: s.allocation.epsilon,
            is_leader: s.trigger.mode == TriggerMode::Node && s.trigger.leader == Some(id),
            transport: Transport {
                seed: s.seed,
                faults: s.link_faults.clone(),
                dt: s.time.step,
            },
        })
    }

    pub fn estimator(&self, e: Estimator) -> &EstimatorConfig {
        match e {
            Estimator::Power => &self.power,
            Estimator::Soc => &self.soc,
        }
    }
}
