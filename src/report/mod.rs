//! The run report: the paper's claims measured on what actually happened.
//!
//! [`Metrics`] is fed per tick ([`Metrics::observe`]) plus every message and agent
//! event as they occur, by whichever runner played the scenario (in-process `sim`,
//! the multi-process runtime, or a replay of a log), and [`Metrics::report`] turns
//! that into a [`Report`]. Units: time fields end in `_h` (hours, the scenario unit)
//! or `_s` (seconds of simulated time); power in per-unit SoC per hour.

pub mod schedulability;
pub mod timeline;
pub mod trace;
pub mod wire;

pub use bess_bus::run_dir::{ChannelCount, RecordingReport};
pub use bess_bus::timing::{ProcessCpu, TimingReport};

use bess_agent::{AgentEvent, EdgeFunnels, EdgeMessage, Estimator, GuardAction};
use bess_config::{Graph, ValidScenario};
use bess_plant::{Plant, TickBalance};
use serde::{Deserialize, Serialize};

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

    fn recompute_components(&mut self, participating: &[bool], links_up: &[bool]) {
        let (sub, map) = self.graph.active_subgraph(participating, links_up);
        self.components = sub
            .components()
            .into_iter()
            .filter(|c| c.len() >= 2)
            .map(|c| {
                let keep: Vec<bool> = (0..sub.len()).map(|v| c.contains(&v)).collect();
                let all_up = vec![true; sub.edges().len()];
                let (cg, _) = sub.active_subgraph(&keep, &all_up);
                Component {
                    members: c.iter().map(|&v| map[v]).collect(),
                    paper_bound_factor: cg.diameter().unwrap_or(0) as f64 / 2.0,
                    exact_bound_factor: cg.mean_distance_factor().unwrap_or(0.0),
                }
            })
            .collect();
    }

    pub fn observe(&mut self, o: &Observation) {
        self.ticks += 1;
        self.active_edge_ticks += o.links_up.iter().filter(|&&up| up).count() as u64;
        self.last_time = o.time + self.dt;
        if o.topology_changed {
            self.recompute_components(o.participating, o.links_up);
            if o.tick > 0 {
                self.last_change = o.time;
            }
        }
        for (i, e) in o.estimates.iter().enumerate() {
            if let Some(e) = e {
                if !e[0].is_finite() || !e[1].is_finite() {
                    self.non_finite += 1;
                }
            }
            if o.setpoints[i].is_some_and(|p| !p.is_finite()) {
                self.non_finite += 1;
            }
        }
        // Funnel ratios on active edges, with the true estimates of both ends.
        let (edge_ratio_max, per) = (&mut self.edge_ratio_max, &mut self.per);
        self.edge_funnels
            .ratios(o.time, o.estimates, o.links_up, |l, estimator, r| {
                let k = estimator.index();
                edge_ratio_max[l][k] = edge_ratio_max[l][k].max(r);
                per[k].funnel_ratio_max = per[k].funnel_ratio_max.max(r);
                if r >= 1.0 {
                    per[k].funnel_exceeded_ticks += 1;
                }
            });
        for rates in o.h_tilde_rates {
            for (per, &rate) in self.per.iter_mut().zip(rates) {
                per.h_tilde_rate_max = per.h_tilde_rate_max.max(rate);
            }
        }
        // Tracking error against the true average of each component.
        for k in 0..2 {
            let p = self.params[k];
            let steady_rho = self.edges.iter().enumerate().all(|(l, _)| {
                !o.links_up[l]
                    || self
                        .edge_funnels
                        .funnel(l, [Estimator::Power, Estimator::Soc][k])
                        .is_some_and(|f| f.rho(o.time) <= STEADY_RHO_FACTOR * p.rho_inf)
            });
            let settled = o.time - self.last_change >= STEADY_TRACKING_CONSTANTS / p.k_r;
            let steady = steady_rho && settled;
            let mut any = false;
            for c in &self.components {
                let truth: f64 = c
                    .members
                    .iter()
                    .map(|&i| if k == 0 { o.load[i] } else { o.soc[i] })
                    .sum::<f64>()
                    / c.members.len() as f64;
                for &i in &c.members {
                    let Some(e) = o.estimates[i] else { continue };
                    let err = (e[k] - truth).abs();
                    let err = if err.is_nan() { f64::INFINITY } else { err };
                    let per = &mut self.per[k];
                    per.tracking_error_max = per.tracking_error_max.max(err);
                    if steady {
                        any = true;
                        per.steady_error = per.steady_error.max(err);
                        per.steady_ratio_paper = per
                            .steady_ratio_paper
                            .max(err / (c.paper_bound_factor * p.rho_inf));
                        per.steady_ratio_exact = per
                            .steady_ratio_exact
                            .max(err / (c.exact_bound_factor * p.rho_inf));
                    }
                }
            }
            if any {
                self.per[k].steady_ticks += 1;
                self.per[k].steady_start.get_or_insert(o.time);
            }
        }
        // Supply–demand balance, split at the knee (E_a of connected buses ≤ a1).
        let connected: Vec<usize> = (0..o.soc.len()).filter(|&i| o.connected[i]).collect();
        if !connected.is_empty() && self.knee.is_none() {
            let e_a = connected.iter().map(|&i| o.soc[i]).sum::<f64>() / connected.len() as f64;
            if e_a <= self.soc_floor + bess_plant::FLOOR_TOLERANCE {
                self.knee = Some(o.time);
            }
        }
        let gap = (o.balance.supply - o.balance.demand).abs() * self.dt;
        let demand = o.balance.demand.abs() * self.dt;
        if self.knee.is_none() {
            self.imbalance_before += gap;
            self.demand_before += demand;
        } else {
            self.imbalance_after += gap;
            self.demand_after += demand;
        }
        self.last_soc.copy_from_slice(o.soc);
        self.last_connected.copy_from_slice(o.connected);
        if self.trace.as_ref().is_some_and(|t| t.wants(o.tick)) {
            let mut truth = vec![[f64::NAN; 2]; o.soc.len()];
            for c in &self.components {
                let mean = |x: &[f64]| {
                    c.members.iter().map(|&i| x[i]).sum::<f64>() / c.members.len() as f64
                };
                let avg = [mean(o.load), mean(o.soc)];
                for &i in &c.members {
                    truth[i] = avg;
                }
            }
            if let Some(tr) = &mut self.trace {
                tr.sample(o, truth, &self.edge_funnels);
            }
        }
    }

    /// Why estimator `k` had no steady window: too little time after the last
    /// topology change, or a funnel that never came within 2ρ∞.
    fn no_steady_window(&self, k: usize) -> String {
        let p = self.params[k];
        if self.ticks == 0 {
            return "no tick covered".into();
        }
        let settle = STEADY_TRACKING_CONSTANTS / p.k_r;
        let settled_at = self.last_change.max(0.0) + settle;
        if settled_at > self.last_time {
            let since = if self.last_change.is_finite() {
                format!("the last topology change at {:.2} h", self.last_change)
            } else {
                "the start".into()
            };
            format!(
                "no steady window: the run ends at {:.2} h, before 5/k_r = {settle:.2} h have passed since {since}",
                self.last_time
            )
        } else {
            format!(
                "no steady window: from {settled_at:.2} h on, some active edge's funnel ρ stayed above 2ρ∞ = {:.1e} until the end ({:.2} h)",
                STEADY_RHO_FACTOR * p.rho_inf,
                self.last_time
            )
        }
    }

    /// The report; `plant` gives the final SoC and the floor-crossing times.
    pub fn report(&self, plant: &Plant) -> Report {
        let estimators = [Estimator::Power, Estimator::Soc]
            .iter()
            .map(|&e| {
                let k = e.index();
                let p = &self.per[k];
                let pr = self.params[k];
                let edges = self
                    .edges
                    .iter()
                    .enumerate()
                    .map(|(l, &(a, b))| EdgeFunnel {
                        edge: [self.ids[a], self.ids[b]],
                        funnel_ratio_max: self.edge_ratio_max[l][k],
                        certificate_max: self.edge_certificate_max[l][k],
                        certificate_failures: self.edge_certificate_failures[l][k],
                    })
                    .collect();
                let settled: Vec<((u32, u32), wire::DirectedWire)> = self
                    .directed
                    .iter()
                    .filter(|((_, _, est), _)| *est == e)
                    .map(|(&(from, to, _), d)| ((from, to), d.settled()))
                    .collect();
                let seconds = |ticks: u64| ticks as f64 * self.dt * 3600.0;
                let events: Vec<DirectedEvents> = settled
                    .iter()
                    .map(|&((from, to), ref d)| DirectedEvents {
                        from,
                        to,
                        events: d.decisions,
                        messages_on_wire: d.messages,
                        bytes_on_wire: d.messages * wire::BYTES_PER_MESSAGE,
                        min_inter_event_time_s: d.min_gap_ticks.map(seconds),
                    })
                    .collect();
                let w = wire::EstimatorWire::of(settled.iter().map(|(_, d)| d));
                EstimatorReport {
                    estimator: e.name().to_string(),
                    funnel_ratio_max: p.funnel_ratio_max,
                    funnel_reached_one: p.funnel_ratio_max >= 1.0,
                    funnel_exceeded_ticks: p.funnel_exceeded_ticks,
                    edges,
                    steady_window_start_h: p.steady_start,
                    steady_window_ticks: p.steady_ticks,
                    no_steady_window: (p.steady_ticks == 0).then(|| self.no_steady_window(k)),
                    steady_error: (p.steady_ticks > 0).then_some(p.steady_error),
                    steady_bound: self.graph.diameter().unwrap_or(0) as f64 * pr.rho_inf / 2.0,
                    steady_bound_exact: self.graph.mean_distance_factor().unwrap_or(0.0)
                        * pr.rho_inf,
                    steady_error_over_bound: (p.steady_ticks > 0).then_some(p.steady_ratio_paper),
                    steady_error_over_bound_exact: (p.steady_ticks > 0)
                        .then_some(p.steady_ratio_exact),
                    tracking_error_max: p.tracking_error_max,
                    events_total: w.decisions,
                    events,
                    messages_on_wire: w.messages,
                    bytes_on_wire: w.messages * wire::BYTES_PER_MESSAGE,
                    messages_by_cause: w.by_cause,
                    inter_event_histogram: w.histogram,
                    min_inter_event_time_s: w.min_gap_ticks.map(seconds),
                    min_inter_event_ticks: w.min_gap_ticks,
                    h_tilde_rate_max: p.h_tilde_rate_max,
                    link_faults: LinkFaultReport {
                        dropped: p.dropped,
                        duplicated: p.duplicated,
                        delayed: p.delayed,
                    },
                    guard: GuardReport {
                        forced_triggers: p.forced_triggers,
                        margin_exchanges: p.margin_exchanges,
                        retries: p.retries,
                        funnel_violations: p.agent_funnel_violations,
                        funnel_restarts: p.funnel_restarts,
                        certificate_failures: p.certificate_failures,
                        prediction_misses: p.prediction_misses,
                        resyncs: p.resyncs,
                        uncertified_ticks: p.uncertified_ticks,
                        uncertified_max_ticks: p.uncertified_max_ticks,
                        edge_ticks: self.active_edge_ticks,
                    },
                }
            })
            .collect();
        let floor_times: Vec<Option<f64>> = plant
            .batteries
            .iter()
            .map(|b| b.flags.reached_floor_at)
            .collect();
        // Simultaneous depletion is a claim about the batteries on the bus at the end.
        let on_bus: Vec<Option<f64>> = (0..floor_times.len())
            .filter(|&i| plant.topology.is_connected(i))
            .map(|i| floor_times[i])
            .collect();
        let reached: Vec<f64> = on_bus.iter().flatten().copied().collect();
        let spread = |v: &[f64]| -> Option<f64> {
            let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = v.iter().copied().fold(f64::INFINITY, f64::min);
            (!v.is_empty()).then_some(max - min)
        };
        let connected_soc: Vec<f64> = plant
            .batteries
            .iter()
            .enumerate()
            .filter(|(i, _)| plant.topology.is_connected(*i))
            .map(|(_, b)| b.soc)
            .collect();
        Report {
            scenario: String::new(),
            certified: self.certified,
            batteries: self.ids.len(),
            ticks: self.ticks,
            simulated_h: self.last_time,
            estimators,
            supply_demand: SupplyDemand {
                knee_h: self.knee,
                imbalance_before_knee: self.imbalance_before,
                imbalance_after_knee: self.imbalance_after,
                demand_before_knee: self.demand_before,
                demand_after_knee: self.demand_after,
                relative_imbalance_before_knee: rel(self.imbalance_before, self.demand_before),
            },
            depletion: Depletion {
                floor_times_h: floor_times.clone(),
                floor_time_spread_h: if reached.len() == on_bus.len() {
                    spread(&reached)
                } else {
                    None
                },
                batteries_reached_floor: floor_times.iter().flatten().count(),
                final_soc: plant.batteries.iter().map(|b| b.soc).collect(),
                final_soc_spread: spread(&connected_soc).unwrap_or(0.0),
            },
            non_finite_values: self.non_finite,
            timing: None,
            recording: None,
            schedulability: None,
            coverage: Coverage::whole(self.ticks),
            supervision: None,
            failures: Vec::new(),
            timeline: self.timeline.clone(),
            agents: Vec::new(),
        }
    }
}

fn rel(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        0.0
    }
}

/// One undirected edge's worst funnel ratio |δ_l|/ρ_l over the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EdgeFunnel {
    pub edge: [u32; 2],
    pub funnel_ratio_max: f64,
    /// Certified protocol: the edge's largest certificate C over the run, as its
    /// ends computed it (their `CertificateRecord` events); < 1 proves the funnel on
    /// the edge wherever its premises held (see the estimator's guard).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certificate_max: Option<f64>,
    /// Certified protocol: ticks with C ≥ 1 on this edge.
    #[serde(default)]
    pub certificate_failures: u64,
}

/// Trigger decisions and messages on one directed edge.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DirectedEvents {
    pub from: u32,
    pub to: u32,
    /// Trigger decisions (distinct sent ticks) that reached the wire.
    pub events: u64,
    /// Every message on the wire, duplicates included, and their bytes.
    #[serde(default)]
    pub messages_on_wire: u64,
    #[serde(default)]
    pub bytes_on_wire: u64,
    /// Smallest gap between two trigger decisions.
    pub min_inter_event_time_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GuardReport {
    /// Triggers forced because the monitored h was non-finite or |ξ| ≥ 1.
    pub forced_triggers: u64,
    /// Exchanges forced because a tick's step would have moved a ξ past half its
    /// remaining margin.
    pub margin_exchanges: u64,
    /// Exchange requests sent again after going unanswered (lost or late).
    pub retries: u64,
    /// Exchanged pairs with |ξ| ≥ 1 (funnel left; funnel restarted), per edge once.
    pub funnel_violations: u64,
    /// Funnel restarts (plug-and-play rejoin or violation), per edge once.
    pub funnel_restarts: u64,
    /// Certified protocol: edge-ticks with certificate C ≥ 1 (the funnel not
    /// proven there; restarted around C), per edge once.
    #[serde(default)]
    pub certificate_failures: u64,
    /// Certified protocol: edge-end ticks whose own model error exceeded its bound
    /// (the prediction bound did not hold: that tick's certificate is not proven).
    #[serde(default)]
    pub prediction_misses: u64,
    /// Certified protocol: edge resets (a late or lost update, skipped ticks),
    /// per edge once: uncertified until the two ends pair again.
    #[serde(default)]
    pub resyncs: u64,
    /// Certified protocol: edge-ticks uncertified after resets, in all and the
    /// longest stretch.
    #[serde(default)]
    pub uncertified_ticks: u64,
    #[serde(default)]
    pub uncertified_max_ticks: u64,
    /// Edge-ticks with the edge up: what the certificate is judged over.
    #[serde(default)]
    pub edge_ticks: u64,
}

/// Messages the lossy-link transport dropped, duplicated or delayed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct LinkFaultReport {
    pub dropped: u64,
    pub duplicated: u64,
    pub delayed: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EstimatorReport {
    pub estimator: String,
    /// max over edges and ticks of |δ_l|/ρ_l(t), with both ends' true estimates.
    pub funnel_ratio_max: f64,
    pub funnel_reached_one: bool,
    /// Edge-ticks with |δ_l| ≥ ρ_l.
    pub funnel_exceeded_ticks: u64,
    pub edges: Vec<EdgeFunnel>,
    /// Steady window: every active funnel within 2ρ∞ and 5/k_r after the last
    /// topology change.
    pub steady_window_start_h: Option<f64>,
    pub steady_window_ticks: u64,
    /// Why there is no steady window (and so no steady error), when there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_steady_window: Option<String>,
    /// max_i |x̂_i − true average| in the steady window (P: vs D_a, SoC: vs E_a).
    pub steady_error: Option<f64>,
    /// Paper's bound Diam(G)·ρ∞/2 (eq. 11/18) on the scenario graph.
    pub steady_bound: f64,
    /// Exact bound ρ∞·max_i (1/n)Σ_j dist(i,j) on the scenario graph.
    pub steady_bound_exact: f64,
    /// Worst error/bound ratio, each agent against the bound of its own component.
    pub steady_error_over_bound: Option<f64>,
    pub steady_error_over_bound_exact: Option<f64>,
    /// max_i |x̂_i − true average| over the whole run (transients included).
    pub tracking_error_max: f64,
    /// Trigger decisions over all directed edges (the trigger rule or the funnel
    /// guard sent a message; see `messages_by_cause` for the rest of the traffic).
    pub events_total: u64,
    pub events: Vec<DirectedEvents>,
    /// Every message that went on the wire (duplicate copies included; dropped
    /// ones are not on the wire, see `link_faults`), and their bytes
    /// ([`wire::BYTES_PER_MESSAGE`] each).
    #[serde(default)]
    pub messages_on_wire: u64,
    #[serde(default)]
    pub bytes_on_wire: u64,
    #[serde(default)]
    pub messages_by_cause: wire::ByCause,
    /// Inter-event times of trigger decisions per directed edge, bucketed.
    #[serde(default)]
    pub inter_event_histogram: Vec<wire::InterEventBucket>,
    /// Zeno check: smallest gap between two trigger decisions on one directed edge.
    pub min_inter_event_time_s: Option<f64>,
    pub min_inter_event_ticks: Option<u64>,
    /// Largest observed |dh̃/dt| (per hour): the h̄ of eq. (16)-(17) actually seen.
    pub h_tilde_rate_max: f64,
    /// Faults injected into this estimator's messages (lossy links).
    pub link_faults: LinkFaultReport,
    pub guard: GuardReport,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SupplyDemand {
    /// First time the connected buses' average SoC E_a reached a1.
    pub knee_h: Option<f64>,
    /// ∫|ΣP − ΣD| dt before / after the knee (pu SoC).
    pub imbalance_before_knee: f64,
    pub imbalance_after_knee: f64,
    /// ∫ΣD dt before / after the knee, for scale.
    pub demand_before_knee: f64,
    pub demand_after_knee: f64,
    pub relative_imbalance_before_knee: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Depletion {
    /// Per battery, first time E_i ≤ a1.
    pub floor_times_h: Vec<Option<f64>>,
    /// max − min of the floor times of the batteries connected at the end (None
    /// unless each of them reached a1).
    pub floor_time_spread_h: Option<f64>,
    pub batteries_reached_floor: usize,
    pub final_soc: Vec<f64>,
    /// max − min of the final SoC of connected batteries.
    pub final_soc_spread: f64,
}

/// What ran a battery's agent (a run's report lists one per battery).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentRun {
    pub battery: u32,
    /// `bess-agent`, or the external program with its own arguments.
    pub program: String,
    pub external: bool,
    /// What its process is called in messages and CPU lines
    /// (`python3 my_agent.py (battery 2)`).
    #[serde(default)]
    pub process: String,
}

/// The report of one run (`bess-hil sim --json` writes this).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Report {
    pub scenario: String,
    /// Edge events use the certified protocol: each estimator's guard then says
    /// whether the funnel was proven at every tick.
    #[serde(default)]
    pub certified: bool,
    pub batteries: usize,
    pub ticks: u64,
    pub simulated_h: f64,
    pub estimators: Vec<EstimatorReport>,
    pub supply_demand: SupplyDemand,
    pub depletion: Depletion,
    /// NaN/∞ estimates or setpoints seen (must be 0).
    pub non_finite_values: u64,
    /// Real-time figures, for multi-process runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<TimingReport>,
    /// What was recorded, for recorded runs and replays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingReport>,
    /// The schedulability report from the run's log (recorded runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedulability: Option<crate::report::schedulability::Schedulability>,
    /// Which part of the scenario the claims above were measured on: all of it, or
    /// (a stopped run, a cut or damaged log) the ticks before `ticks_covered`.
    #[serde(default)]
    pub coverage: Coverage,
    /// Unplanned process failures and what the supervisor did about them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supervision: Option<SupervisionReport>,
    /// Every process of the run that failed (crashed, was killed, exited non-zero),
    /// as the launcher saw it; empty for a clean run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<String>,
    /// Every planned scenario event and every supervision event, in tick order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub timeline: Vec<timeline::TimelineEntry>,
    /// What ran each battery's agent that this run's launcher started (a run across
    /// hosts: the plant host's; each other host prints its own). Empty in `sim` and replay.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub agents: Vec<AgentRun>,
}

/// What a report's claims stand on. A partial report measures every claim over
/// ticks `0..ticks_covered` only and says why it stops there.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct Coverage {
    /// True when every planned tick was played (run) or has complete inputs (log).
    pub complete: bool,
    /// Why the report stops early (a failure, a signal, the end of a cut log, a gap).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub ticks_planned: u64,
    /// Claims are measured over ticks `0..ticks_covered`.
    pub ticks_covered: u64,
    /// Sequence gaps in the recorded channels the report needs, in log order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gaps: Vec<ChannelGap>,
    /// Chunks of the log dropped for failing their integrity check.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub corrupt_chunks: Vec<String>,
}

impl Coverage {
    /// Every one of `ticks` played.
    pub fn whole(ticks: u64) -> Coverage {
        Coverage {
            complete: true,
            ticks_planned: ticks,
            ticks_covered: ticks,
            ..Coverage::default()
        }
    }
}

/// Samples one sender never delivered on one channel (its sequence numbers jump).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ChannelGap {
    pub topic: String,
    pub sender: u32,
    /// Samples missing between the two recorded ones.
    pub missing: u64,
    /// Tick of the last sample before the gap.
    pub after_tick: u64,
}

/// One unplanned exit of an agent process.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Crash {
    pub battery: u32,
    pub pid: u32,
    /// The plant tick at which the supervisor saw it.
    pub tick: u64,
    /// "signal 9", "exit code 2", …
    pub how: String,
}

/// Unplanned agent exits, restarts, and how long each battery ran without its agent.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct SupervisionReport {
    pub policy: String,
    pub crashes: Vec<Crash>,
    /// `(battery, tick)` of each respawn the supervisor made.
    pub restarts: Vec<(u32, u64)>,
    /// Per battery (file order): ticks its bus ran without a live agent after a crash.
    pub ticks_without_agent: Vec<u64>,
    /// Batteries left without an agent (restart limit reached or policy `never`).
    pub given_up: Vec<u32>,
}

impl Report {
    pub fn estimator(&self, e: Estimator) -> &EstimatorReport {
        &self.estimators[e.index()]
    }
}

impl Report {
    /// Battery `id`'s agent as the report names it: `agent 2`, or an external
    /// program under its own name (`python3 my_agent.py (battery 2)`).
    pub fn agent_name(&self, id: u32) -> String {
        self.agents
            .iter()
            .find(|a| a.battery == id && a.external && !a.process.is_empty())
            .map_or(format!("agent {id}"), |a| a.process.clone())
    }
}

/// "proven on 99.98 % of edge-ticks" (of the edge-ticks with the edge up).
fn proven_share(g: &GuardReport) -> String {
    if g.edge_ticks == 0 {
        return "no edge-tick measured".into();
    }
    let unproven = g.uncertified_ticks + g.certificate_failures + g.prediction_misses;
    let share = 100.0 * (1.0 - unproven as f64 / g.edge_ticks as f64).max(0.0);
    format!("proven on {share:.2} % of {} edge-ticks", g.edge_ticks)
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "scenario {}: {} batteries, {} ticks, {:.3} h simulated",
            self.scenario, self.batteries, self.ticks, self.simulated_h
        )?;
        let c = &self.coverage;
        if !c.complete {
            let why = c
                .reason
                .as_ref()
                .map_or(String::new(), |r| format!(" ({r})"));
            if c.ticks_covered == 0 {
                writeln!(f, "PARTIAL: no tick of {} is covered{why}", c.ticks_planned)?;
            } else {
                writeln!(
                    f,
                    "PARTIAL: claims cover ticks 0–{} of {} only{why}",
                    c.ticks_covered - 1,
                    c.ticks_planned,
                )?;
            }
        }
        for g in &c.gaps {
            writeln!(
                f,
                "  gap on {} (sender {}): {} samples missing after tick {}",
                g.topic, g.sender, g.missing, g.after_tick
            )?;
        }
        for x in &c.corrupt_chunks {
            writeln!(f, "  dropped corrupt {x}")?;
        }
        // A claim over no tick is no claim: with nothing covered the maxima below
        // are their starting zeros, not measurements.
        let measured = c.ticks_covered > 0;
        for e in &self.estimators {
            writeln!(f, "{} estimator", e.estimator)?;
            if measured {
                writeln!(
                    f,
                    "  funnel ratio max      {:.4}{}",
                    e.funnel_ratio_max,
                    if e.funnel_reached_one {
                        "  FUNNEL LEFT"
                    } else {
                        "  (< 1: held)"
                    }
                )?;
            } else {
                writeln!(f, "  funnel ratio max      not measured (no tick covered)")?;
            }
            match (e.steady_error, e.steady_window_start_h) {
                (Some(err), Some(from)) => writeln!(
                    f,
                    "  steady error          {err:.6} (bound Diam·ρ∞/2 = {:.3e}, exact {:.3e}; from {from:.2} h)",
                    e.steady_bound, e.steady_bound_exact,
                )?,
                _ => writeln!(
                    f,
                    "  steady error          — ({}; bound Diam·ρ∞/2 = {:.3e})",
                    e.no_steady_window.as_deref().unwrap_or("no steady window"),
                    e.steady_bound
                )?,
            }
            writeln!(
                f,
                "  events                {} trigger decisions; min inter-event {}",
                e.events_total,
                e.min_inter_event_time_s.map_or(
                    "— (no directed edge had two events)".to_string(),
                    |s| format!("{s:.2} s")
                )
            )?;
            let causes: Vec<String> = e
                .messages_by_cause
                .nonzero()
                .into_iter()
                .map(|(name, n)| format!("{n} {name}"))
                .collect();
            writeln!(
                f,
                "  on the wire           {} messages, {:.1} kB ({})",
                e.messages_on_wire,
                e.bytes_on_wire as f64 / 1e3,
                causes.join(", ")
            )?;
            let hist: Vec<String> = e
                .inter_event_histogram
                .iter()
                .filter(|b| b.count > 0)
                .map(|b| match b.below_s {
                    Some(s) => format!("<{s} s: {}", b.count),
                    None => format!("longer: {}", b.count),
                })
                .collect();
            if !hist.is_empty() {
                writeln!(f, "  inter-event times     {}", hist.join(", "))?;
            }
            for d in &e.events {
                write!(f, "    {}→{}: {}", d.from, d.to, d.events)?;
            }
            writeln!(f)?;
            writeln!(
                f,
                "  guard                 {} forced triggers, {} margin exchanges, {} violations, {} funnel restarts",
                e.guard.forced_triggers, e.guard.margin_exchanges, e.guard.funnel_violations, e.guard.funnel_restarts
            )?;
            if self.certified {
                let g = &e.guard;
                let bounds: Vec<String> = e
                    .edges
                    .iter()
                    .filter_map(|x| {
                        x.certificate_max
                            .map(|c| format!("{}–{} {c:.3}", x.edge[0], x.edge[1]))
                    })
                    .collect();
                writeln!(
                    f,
                    "  max C per edge        {}",
                    if bounds.is_empty() {
                        "— (no end computed a certificate)".to_string()
                    } else {
                        bounds.join(", ")
                    }
                )?;
                // An edge none of whose ends recorded a certificate (one end runs
                // another protocol, or the edge was never up) is not proven by the
                // absence of its failures.
                let uncertified: Vec<String> = e
                    .edges
                    .iter()
                    .filter(|x| x.certificate_max.is_none())
                    .map(|x| format!("{}–{}", x.edge[0], x.edge[1]))
                    .collect();
                if !measured {
                    writeln!(f, "  certificate           not proven: no tick covered")?;
                } else if g.certificate_failures + g.prediction_misses > 0 {
                    // A certificate that failed: the funnel is not proven there.
                    writeln!(
                        f,
                        "  certificate           NOT proven: {} failures (C ≥ 1), {} prediction misses; {}",
                        g.certificate_failures, g.prediction_misses, proven_share(g)
                    )?;
                } else if g.resyncs > 0 && uncertified.is_empty() {
                    // Resets leave a few edge-ticks unproven; nothing failed.
                    writeln!(
                        f,
                        "  certificate           {}; {} uncertified (longest {}) after {} edge resets (a late or lost update, or skipped ticks); no certificate failed",
                        proven_share(g), g.uncertified_ticks, g.uncertified_max_ticks, g.resyncs
                    )?;
                } else if !uncertified.is_empty() {
                    writeln!(
                        f,
                        "  certificate           NOT proven on edge {}: no certificate was computed there (an end that does not run the certified protocol, or an edge never up); C < 1 and its premises held on the others",
                        uncertified.join(", ")
                    )?;
                } else {
                    writeln!(
                        f,
                        "  certificate           C < 1 and its premises held at every tick (funnel proven on every edge)"
                    )?;
                }
            }
            let lf = &e.link_faults;
            if lf.dropped + lf.duplicated + lf.delayed + e.guard.retries > 0 {
                writeln!(
                    f,
                    "  lossy links           {} dropped, {} duplicated, {} delayed; {} requests retried",
                    lf.dropped, lf.duplicated, lf.delayed, e.guard.retries
                )?;
            }
        }
        let sd = &self.supply_demand;
        writeln!(
            f,
            "supply–demand ∫|ΣP−ΣD|: {:.3e} before the knee ({:.3}% of demand), {:.3e} after; knee at {}",
            sd.imbalance_before_knee,
            100.0 * sd.relative_imbalance_before_knee,
            sd.imbalance_after_knee,
            sd.knee_h.map_or(
                "— (the connected buses' average SoC never fell to the floor a1)".to_string(),
                |h| format!("{h:.3} h")
            )
        )?;
        let d = &self.depletion;
        writeln!(
            f,
            "depletion: {}/{} reached a1, spread of times {}, final SoC spread {:.3e}",
            d.batteries_reached_floor,
            d.floor_times_h.len(),
            d.floor_time_spread_h.map_or(
                "— (not every battery on the bus reached a1)".to_string(),
                |h| format!("{h:.3} h")
            ),
            d.final_soc_spread
        )?;
        if !self.timeline.is_empty() {
            write!(f, "timeline")?;
            for e in &self.timeline {
                write!(f, "\n{}", timeline::line(e))?;
            }
            writeln!(f)?;
        }
        write!(f, "non-finite values: {}", self.non_finite_values)?;
        for x in &self.failures {
            write!(f, "\nFAILED: {x}")?;
        }
        if let Some(s) = &self.supervision {
            write!(
                f,
                "\nsupervision ({}): {} crashes, {} restarts",
                if s.policy.is_empty() {
                    "as recorded"
                } else {
                    &s.policy
                },
                s.crashes.len(),
                s.restarts.len()
            )?;
            for c in &s.crashes {
                write!(
                    f,
                    "\n  {} (pid {}) crashed at tick {}: {}",
                    self.agent_name(c.battery),
                    c.pid,
                    c.tick,
                    c.how
                )?;
            }
            if !s.given_up.is_empty() {
                write!(f, "\n  left without an agent: {:?}", s.given_up)?;
            }
            if s.ticks_without_agent.iter().any(|&t| t > 0) {
                write!(
                    f,
                    "\n  ticks without an agent per battery: {:?}",
                    s.ticks_without_agent
                )?;
            }
        }
        match &self.timing {
            Some(t) if t.mode == bess_bus::Mode::Lockstep.as_str() => write!(
                f,
                "\ntiming (lockstep): {} ticks in {:.2} s ({:.0} ticks/s); no deadlines, so no lateness or late setpoints",
                t.ticks,
                t.wall_s,
                t.ticks as f64 / t.wall_s.max(1e-9)
            )?,
            Some(t) => write!(
                f,
                "\ntiming ({}): {} ticks in {:.2} s; lateness p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {} misses, {} overruns ({}); late setpoints per battery {:?}",
                t.mode, t.ticks, t.wall_s, t.lateness_p50_us, t.lateness_p99_us, t.lateness_max_us,
                t.deadline_misses, t.overruns, t.overrun_policy, t.late_setpoints
            )?,
            None => {}
        }
        let external: Vec<String> = self
            .agents
            .iter()
            .filter(|a| a.external)
            .map(|a| format!("battery {}: {}", a.battery, a.program))
            .collect();
        if !external.is_empty() {
            write!(f, "\nexternal agents: {}", external.join("; "))?;
        }
        if let Some(r) = &self.recording {
            write!(
                f,
                "\nrecorded: {} messages on {} channels in {} file(s), {:.1} MB ({:.0} B per battery and tick); lost {}; recorder lag max {:.1} µs, backlog max {}",
                r.messages,
                r.channels.len(),
                r.files.len(),
                r.bytes as f64 / 1e6,
                r.bytes_per_agent_tick,
                r.lost,
                r.lag_max_us,
                r.backlog_max
            )?;
            if r.unfinished {
                write!(f, "; the log ends early (its writer did not finish it: lag and backlog as of its last status sample)")?;
            }
            for c in r.channels.iter().filter(|c| c.lost > 0) {
                write!(
                    f,
                    "\n  lost on {}: {} of {}",
                    c.topic,
                    c.lost,
                    c.messages + c.lost
                )?;
            }
        }
        Ok(())
    }
}
