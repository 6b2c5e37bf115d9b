//! The accumulator of a run's report: [`Metrics`] takes every tick's
//! [`Observation`], every message and every agent event, and keeps the running
//! maxima, counts and integrals the report's claims are made of. Folding in a
//! tick is in `observe`, turning it all into a [`crate::report::Report`] in `summary`.

mod observe;
mod summary;

use super::{timeline, wire};
use bess_agent::{AgentEvent, EdgeFunnels, EdgeMessage, Estimator, GuardAction};
use bess_config::{Graph, ValidScenario};
use bess_plant::TickBalance;

/// What a runner saw at one tick (values at t_k, before integrating the tick).
pub struct Observation<'a> {
    pub tick: u64,
    pub time: f64,
    pub soc: &'a [f64],
    pub load: &'a [f64],
    /// Setpoint P_i applied (None: no live agent).
    pub setpoints: &'a [Option<f64>],
    /// `[P̂_a,i, Ê_a,i]` of live agents.
    pub estimates: &'a [Option<[f64; 2]>],
    /// Per agent, `[power, soc]` max |dh̃/dt| seen this tick.
    pub h_tilde_rates: &'a [[f64; 2]],
    /// Connected and alive: takes part in the estimation.
    pub participating: &'a [bool],
    /// Bus connected to the network.
    pub connected: &'a [bool],
    pub links_up: &'a [bool],
    pub topology_changed: bool,
    pub balance: TickBalance,
}

/// A steady window starts once every active funnel is within this factor of ρ∞ ...
const STEADY_RHO_FACTOR: f64 = 2.0;
/// ... and this many tracking time constants 1/k_r have passed since the last
/// topology change.
const STEADY_TRACKING_CONSTANTS: f64 = 5.0;

struct Component {
    members: Vec<usize>,
    paper_bound_factor: f64,
    exact_bound_factor: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct PerEstimator {
    funnel_ratio_max: f64,
    funnel_exceeded_ticks: u64,
    steady_ticks: u64,
    steady_start: Option<f64>,
    steady_error: f64,
    steady_ratio_paper: f64,
    steady_ratio_exact: f64,
    tracking_error_max: f64,
    h_tilde_rate_max: f64,
    forced_triggers: u64,
    margin_exchanges: u64,
    retries: u64,
    dropped: u64,
    duplicated: u64,
    delayed: u64,
    agent_funnel_violations: u64,
    funnel_restarts: u64,
    certificate_failures: u64,
    prediction_misses: u64,
    resyncs: u64,
    uncertified_ticks: u64,
    uncertified_max_ticks: u64,
}

/// Accumulates a run's observations.
pub struct Metrics {
    ids: Vec<u32>,
    edges: Vec<(usize, usize)>,
    graph: Graph,
    /// Each edge's funnel, from the agents' events.
    edge_funnels: EdgeFunnels,
    dt: f64,
    soc_floor: f64,
    params: [bess_config::EstimatorParams; 2],
    edge_ratio_max: Vec<[f64; 2]>,
    /// Certified protocol, per edge: its largest certificate C (from both ends'
    /// records), and its certificate failures.
    edge_certificate_max: Vec<[Option<f64>; 2]>,
    edge_certificate_failures: Vec<[u64; 2]>,
    directed: std::collections::BTreeMap<(u32, u32, Estimator), wire::DirectedWire>,
    per: [PerEstimator; 2],
    components: Vec<Component>,
    last_change: f64,
    knee: Option<f64>,
    imbalance_before: f64,
    imbalance_after: f64,
    demand_before: f64,
    demand_after: f64,
    non_finite: u64,
    ticks: u64,
    last_time: f64,
    last_soc: Vec<f64>,
    last_connected: Vec<bool>,
    /// Sampled time series for figures (off unless asked for).
    pub trace: Option<crate::report::trace::Trace>,
    certified: bool,
    /// Edge-ticks with the edge up (the certificate's denominator).
    active_edge_ticks: u64,
    /// The scenario's planned events ([`timeline::planned`]).
    timeline: Vec<timeline::TimelineEntry>,
}

impl Metrics {
    pub fn new(v: &ValidScenario) -> Metrics {
        let s = &v.scenario;
        Metrics {
            ids: v.ids.clone(),
            edges: v.graph.edges().to_vec(),
            graph: v.graph.clone(),
            dt: s.time.step,
            soc_floor: s.soc_floor,
            certified: s.certified(),
            params: [s.estimator.power, s.estimator.soc],
            edge_funnels: EdgeFunnels::new(
                &v.ids,
                v.graph.edges(),
                [s.estimator.power, s.estimator.soc],
            ),
            edge_ratio_max: vec![[0.0; 2]; v.graph.edges().len()],
            edge_certificate_max: vec![[None; 2]; v.graph.edges().len()],
            edge_certificate_failures: vec![[0; 2]; v.graph.edges().len()],
            directed: Default::default(),
            per: Default::default(),
            components: Vec::new(),
            last_change: f64::NEG_INFINITY,
            knee: None,
            imbalance_before: 0.0,
            imbalance_after: 0.0,
            demand_before: 0.0,
            demand_after: 0.0,
            non_finite: 0,
            ticks: 0,
            last_time: 0.0,
            last_soc: s.batteries.iter().map(|b| b.soc0).collect(),
            last_connected: vec![true; v.len()],
            trace: None,
            active_edge_ticks: 0,
            timeline: timeline::planned(v),
        }
    }

    fn edge_of(&self, a: u32, b: u32) -> Option<usize> {
        self.edge_funnels.edge_of(a, b)
    }

    /// A message went on the wire at time `t` (the tick it went on the wire).
    pub fn on_message(&mut self, m: &EdgeMessage, t: f64) {
        let dt = self.dt;
        self.directed
            .entry((m.from, m.to, m.estimator))
            .or_insert_with(|| wire::DirectedWire::new(dt))
            .on_message(m);
        if let Some(tr) = &mut self.trace {
            tr.events.push((t, m.from, m.to, m.estimator.index() as u8));
        }
    }

    /// Also sample the run's time series, about `samples` times (see [`crate::trace`]).
    pub fn with_trace(mut self, ticks: u64, samples: u64) -> Metrics {
        let edges = self
            .edges
            .iter()
            .map(|&(a, b)| (self.ids[a], self.ids[b]))
            .collect();
        self.trace = Some(crate::report::trace::Trace::new(
            self.ids.clone(),
            edges,
            ticks,
            samples,
        ));
        self
    }

    /// An agent reported an event at time `t`.
    pub fn on_agent_event(&mut self, from: u32, e: &AgentEvent, _t: f64) {
        let changed_edge = self.edge_funnels.on_agent_event(from, e);
        match *e {
            AgentEvent::FunnelStarted {
                peer,
                estimator,
                restart,
                ..
            } => {
                // Both ends report the same restart; count it once (lower id).
                if changed_edge.is_some() && restart && from < peer {
                    self.per[estimator.index()].funnel_restarts += 1;
                }
            }
            AgentEvent::EdgeDropped { .. } => {}
            AgentEvent::FunnelViolation {
                estimator, peer, ..
            } => {
                if from < peer {
                    self.per[estimator.index()].agent_funnel_violations += 1;
                }
            }
            AgentEvent::CertificateRecord {
                peer,
                estimator,
                certificate,
            } => {
                // Both ends compute the same C (they differ only while an edge is
                // being reset): the edge's largest is the larger of their records.
                if let Some(l) = self.edge_of(from, peer) {
                    let m = &mut self.edge_certificate_max[l][estimator.index()];
                    *m = Some(m.map_or(certificate, |m| m.max(certificate)));
                }
            }
            AgentEvent::CertificateFailed {
                estimator, peer, ..
            } => {
                // Both ends see the same certificate: count it once (lower id).
                if from < peer {
                    self.per[estimator.index()].certificate_failures += 1;
                    if let Some(l) = self.edge_of(from, peer) {
                        self.edge_certificate_failures[l][estimator.index()] += 1;
                    }
                }
            }
            AgentEvent::LinkFault {
                estimator,
                copies,
                delay_ticks,
                ..
            } => {
                let per = &mut self.per[estimator.index()];
                per.dropped += (copies == 0) as u64;
                per.duplicated += (copies > 1) as u64;
                per.delayed += (copies > 0 && delay_ticks > 0) as u64;
            }
            AgentEvent::Recertified {
                estimator,
                peer,
                after_ticks,
            } => {
                if from < peer {
                    let per = &mut self.per[estimator.index()];
                    per.uncertified_ticks += after_ticks;
                    per.uncertified_max_ticks = per.uncertified_max_ticks.max(after_ticks);
                }
            }
            AgentEvent::Guard {
                estimator,
                action,
                peer,
            } => match action {
                GuardAction::ForcedTrigger => self.per[estimator.index()].forced_triggers += 1,
                GuardAction::MarginExchange => self.per[estimator.index()].margin_exchanges += 1,
                GuardAction::Retry => self.per[estimator.index()].retries += 1,
                GuardAction::PredictionMissed => self.per[estimator.index()].prediction_misses += 1,
                GuardAction::Resync => {
                    // Both ends reset: count the edge's reset once (lower id).
                    if from < peer {
                        self.per[estimator.index()].resyncs += 1
                    }
                }
            },
        }
    }
}
