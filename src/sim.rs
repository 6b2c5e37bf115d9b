//! Deterministic in-process runner: the plant and every agent in one loop.
//!
//! Tick k: timeline events → link changes to both ends → each live agent steps on
//! its measurement at t_k and the messages sent to it at tick k−1 → the plant
//! integrates eq. (1) over the tick with the setpoints → the metrics observe it.

use crate::report::{Metrics, Observation, Report};
use bess_agent::{Agent, AgentConfig, EdgeMessage, LinkChange, Measurement, StepInput, StepOutput};
use bess_config::ValidScenario;
use bess_plant::{Plant, TopologyChange};

/// The whole system in one process.
pub struct Sim<'a> {
    pub scenario: &'a ValidScenario,
    pub plant: Plant,
    /// `None` while a battery's agent is dead (killed, not yet restarted).
    pub agents: Vec<Option<Agent>>,
    outputs: Vec<StepOutput>,
    /// Messages sent at the previous tick, per receiving agent index.
    inboxes: Vec<Vec<EdgeMessage>>,
    /// Messages a lossy link delays: `(tick the sender puts it on the wire, message)`.
    delayed: Vec<(u64, EdgeMessage)>,
    links: Vec<Vec<LinkChange>>,
    changes: Vec<TopologyChange>,
    restarted: Vec<usize>,
    pub metrics: Metrics,
    tick: u64,
    /// Every setpoint of the run, if recording was asked for: `(tick, index, P_i)`.
    pub setpoint_log: Option<Vec<(u64, usize, f64)>>,
    /// Every message sent, if recording was asked for.
    pub message_log: Option<Vec<EdgeMessage>>,
}

impl<'a> Sim<'a> {
    pub fn new(scenario: &'a ValidScenario) -> Sim<'a> {
        let n = scenario.len();
        let agents = scenario
            .ids
            .iter()
            .map(|&id| {
                AgentConfig::from_scenario(scenario, id)
                    .ok()
                    .map(Agent::new)
            })
            .collect();
        Sim {
            scenario,
            plant: Plant::new(scenario),
            agents,
            outputs: vec![StepOutput::default(); n],
            inboxes: vec![Vec::new(); n],
            delayed: Vec::new(),
            links: vec![Vec::new(); n],
            changes: Vec::new(),
            restarted: Vec::new(),
            metrics: Metrics::new(scenario),
            tick: 0,
            setpoint_log: None,
            message_log: None,
        }
    }

    pub fn ticks(&self) -> u64 {
        self.scenario.scenario.time.ticks()
    }

    pub fn done(&self) -> bool {
        self.tick >= self.ticks()
    }

    /// Plays one tick.
    pub fn step(&mut self) {
        let v = self.scenario;
        let time = v.scenario.time;
        let (k, t, dt) = (self.tick, time.time_of(self.tick), time.step);

        self.changes.clear();
        self.restarted.clear();
        self.plant
            .events_at(k, &mut self.changes, &mut self.restarted);
        for l in &mut self.links {
            l.clear();
        }
        for c in &self.changes {
            let (ia, ib) = (v.index_of(c.a), v.index_of(c.b));
            if let (Some(ia), Some(ib)) = (ia, ib) {
                let (da, db) = if c.up {
                    (LinkChange::Up { peer: c.b }, LinkChange::Up { peer: c.a })
                } else {
                    (
                        LinkChange::Down { peer: c.b },
                        LinkChange::Down { peer: c.a },
                    )
                };
                self.links[ia].push(da);
                self.links[ib].push(db);
            }
        }
        for i in 0..v.len() {
            if !self.plant.topology.is_alive(i) {
                self.agents[i] = None;
                let id = v.ids[i];
                self.delayed.retain(|(_, m)| m.from != id);
            }
        }
        for &i in &self.restarted {
            self.agents[i] = AgentConfig::from_scenario(v, v.ids[i]).ok().map(Agent::new);
            // A fresh process knows none of its links: tell it which are down.
            if let Some(a) = &self.agents[i] {
                for &peer in &a.config.neighbours {
                    let l = v.index_of(peer).and_then(|j| edge_index(v, i, j));
                    if l.is_some_and(|l| !self.plant.topology.links_up()[l]) {
                        self.links[i].push(LinkChange::Down { peer });
                    }
                }
            }
        }

        let average_load = self.plant.average_load(t);
        let mut setpoints = vec![None; v.len()];
        for (i, setpoint) in setpoints.iter_mut().enumerate() {
            let Some(agent) = &mut self.agents[i] else {
                self.inboxes[i].clear();
                continue;
            };
            let measurement = Measurement {
                soc: self.plant.batteries[i].soc,
                load: self.plant.load(i, t),
                connected: self.plant.topology.is_connected(i),
                average_load: if agent.config.is_leader {
                    average_load
                } else {
                    0.0
                },
            };
            let input = StepInput {
                tick: k,
                time: t,
                measurement,
                links: &self.links[i],
                inbox: &self.inboxes[i],
            };
            agent.step(&input, &mut self.outputs[i]);
            *setpoint = Some(self.outputs[i].setpoint.power);
        }
        for inbox in &mut self.inboxes {
            inbox.clear();
        }
        // Delayed messages whose time has come go on the wire (a dead sender's
        // queue died with it: see the kill handling above).
        let mut i = 0;
        while i < self.delayed.len() {
            if self.delayed[i].0 == k {
                let (_, m) = self.delayed.swap_remove(i);
                self.metrics.on_message(&m, t);
                if let Some(j) = v.index_of(m.to) {
                    self.inboxes[j].push(m);
                }
            } else {
                i += 1;
            }
        }
        for i in 0..v.len() {
            if self.agents[i].is_none() {
                continue;
            }
            if let Some(log) = &mut self.message_log {
                log.extend_from_slice(&self.outputs[i].messages);
            }
            // The transport's verdict: on the wire now (delivered next tick), later,
            // twice, or never. The metrics count what goes on the wire, when it does.
            for (m, verdict) in self.outputs[i]
                .messages
                .iter()
                .zip(&self.outputs[i].verdicts)
            {
                for _ in 0..verdict.copies {
                    if verdict.delay_ticks == 0 {
                        self.metrics.on_message(m, t);
                        if let Some(j) = v.index_of(m.to) {
                            self.inboxes[j].push(*m);
                        }
                    } else {
                        self.delayed.push((k + verdict.delay_ticks, *m));
                    }
                }
            }
            for e in &self.outputs[i].events {
                self.metrics.on_agent_event(v.ids[i], e, t);
            }
        }

        let estimates: Vec<Option<[f64; 2]>> = (0..v.len())
            .map(|i| {
                self.agents[i].as_ref().map(|_| {
                    let s = self.outputs[i].setpoint;
                    [s.power_estimate, s.soc_estimate]
                })
            })
            .collect();
        let rates: Vec<[f64; 2]> = (0..v.len())
            .map(|i| {
                let tel = &self.outputs[i].telemetry;
                if self.agents[i].is_some() {
                    [tel[0].h_tilde_rate, tel[1].h_tilde_rate]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        if let Some(log) = &mut self.setpoint_log {
            log.extend(
                setpoints
                    .iter()
                    .enumerate()
                    .filter_map(|(i, p)| p.map(|p| (k, i, p))),
            );
        }
        let changed = !self.changes.is_empty() || k == 0;
        advance_and_observe(
            &mut self.plant,
            &mut self.metrics,
            k,
            t,
            dt,
            &setpoints,
            &estimates,
            &rates,
            changed,
        );
        self.tick += 1;
    }

    /// The report of everything played so far.
    pub fn report(&self) -> Report {
        let mut r = self.metrics.report(&self.plant);
        r.scenario = self.scenario.scenario.name.clone();
        r
    }
}

/// Integrates the plant over tick `k` with the setpoints and lets the metrics
/// observe the tick (values at t_k, the balance over the tick). Shared by every
/// runner so they all measure alike.
#[allow(clippy::too_many_arguments)]
pub fn advance_and_observe(
    plant: &mut Plant,
    metrics: &mut Metrics,
    k: u64,
    t: f64,
    dt: f64,
    setpoints: &[Option<f64>],
    estimates: &[Option<[f64; 2]>],
    rates: &[[f64; 2]],
    topology_changed: bool,
) {
    let n = plant.batteries.len();
    let soc: Vec<f64> = plant.batteries.iter().map(|b| b.soc).collect();
    let load: Vec<f64> = (0..n).map(|i| plant.load(i, t)).collect();
    let connected: Vec<bool> = (0..n).map(|i| plant.topology.is_connected(i)).collect();
    let participating = plant.topology.participating();
    let links_up = plant.topology.links_up().to_vec();
    let balance = plant.advance(setpoints, t, dt);
    metrics.observe(&Observation {
        tick: k,
        time: t,
        soc: &soc,
        load: &load,
        setpoints,
        estimates,
        h_tilde_rates: rates,
        participating: &participating,
        connected: &connected,
        links_up: &links_up,
        topology_changed,
        balance,
    });
}

fn edge_index(v: &ValidScenario, i: usize, j: usize) -> Option<usize> {
    v.graph
        .edges()
        .iter()
        .position(|&e| e == (i.min(j), i.max(j)))
}

/// Plays a whole scenario; `progress(done, total)` is called every 1000 ticks.
pub fn simulate(scenario: &ValidScenario, progress: impl FnMut(u64, u64)) -> Report {
    simulate_logged(scenario, false, progress).0
}

/// Like [`simulate`], and with `log_messages` also returns every message sent.
pub fn simulate_logged(
    scenario: &ValidScenario,
    log_messages: bool,
    mut progress: impl FnMut(u64, u64),
) -> (Report, Vec<EdgeMessage>) {
    let mut sim = Sim::new(scenario);
    if log_messages {
        sim.message_log = Some(Vec::new());
    }
    let total = sim.ticks();
    while !sim.done() {
        sim.step();
        if sim.tick % 1000 == 0 {
            progress(sim.tick, total);
        }
    }
    progress(total, total);
    (sim.report(), sim.message_log.take().unwrap_or_default())
}

/// Every message as CSV: `sent_tick,time_h,from,to,estimator,kind,seq`.
pub fn messages_csv(messages: &[EdgeMessage], step: f64) -> String {
    let mut out = String::from("sent_tick,time_h,from,to,estimator,kind,seq\n");
    for m in messages {
        let kind = match m.payload {
            bess_agent::Payload::Request { .. } => "request",
            bess_agent::Payload::Reply { .. } => "reply",
            bess_agent::Payload::Sample { .. } => "sample",
        };
        out.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            m.sent_tick,
            m.sent_tick as f64 * step,
            m.from,
            m.to,
            m.estimator.name(),
            kind,
            m.seq
        ));
    }
    out
}
