//! `replay verify`: re-executes every agent's step from what the log recorded as
//! its inputs — its plant measurement of the tick and the neighbour messages it
//! reported as applied (telemetry `applied` refs, looked up in the edge channels)
//! — through the same [`StepDriver`] the process runs, and compares every
//! recorded output bit for bit: the setpoint, the edge messages put on the wire,
//! the agent events and the local funnel ratios.
//!
//! An agent process is identified by the pid of its ready announcement: a
//! restarted agent starts a fresh [`StepDriver`] just as the new process did.

use crate::replay::export::flatten;
use crate::replay::{decode, scenario_of};
use anyhow::{anyhow, Context, Result};
use bess_agent::StepDriver;
use bess_agent::{AgentConfig, EdgeMessage};
use bess_agent_wire::{AgentEventWire, EdgeWire, MeasurementWire};
use bess_bus::{
    AgentEventMsg, AppliedRef, Channel, EdgeMsg, MeasurementMsg, SetpointMsg, TelemetryMsg,
};
use bess_recorder::{decode_with_schema, encode, Log, Ros2Message};
use std::collections::{BTreeMap, HashMap};

/// The first recorded output the replay did not reproduce.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub tick: u64,
    pub agent: u32,
    pub field: String,
    pub recorded: String,
    pub replayed: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tick {}, agent {}, {}: recorded {} vs replayed {}",
            self.tick, self.agent, self.field, self.recorded, self.replayed
        )
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Verification {
    /// Agent steps re-executed with every output identical.
    pub identical: u64,
    /// Steps that could not be re-executed because an input is missing from the
    /// log (e.g. the telemetry of a step an agent was SIGKILLed during).
    pub unverifiable: u64,
    pub divergence: Option<Divergence>,
    /// Per battery of the scenario (file order): its steps re-executed identical
    /// and the last tick among them (`None`: none).
    pub by_battery: Vec<(u32, u64, Option<u64>)>,
    /// Ticks the scenario plans.
    pub ticks_planned: u64,
}

impl Verification {
    /// Why this verification does not cover the whole run (`None`: it does): no
    /// step verified, steps that could not be, batteries without a verified step,
    /// or verified steps that stop before the last planned tick.
    pub fn partial(&self) -> Option<String> {
        let mut why = Vec::new();
        if self.identical == 0 {
            why.push("no agent step could be verified".to_string());
        }
        if self.unverifiable > 0 {
            why.push(format!(
                "{} agent-steps not verifiable (inputs missing from the log)",
                self.unverifiable
            ));
        }
        let none: Vec<String> = self
            .by_battery
            .iter()
            .filter(|(_, n, _)| *n == 0)
            .map(|(id, _, _)| id.to_string())
            .collect();
        if !none.is_empty() && self.identical > 0 {
            why.push(format!("no step verified for battery {}", none.join(", ")));
        }
        let last = self.by_battery.iter().filter_map(|b| b.2).max();
        if let Some(last) = last.filter(|&l| l + 1 < self.ticks_planned) {
            why.push(format!(
                "the verified steps end at tick {last} of 0–{}",
                self.ticks_planned.saturating_sub(1)
            ));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

impl std::fmt::Display for Verification {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} agent-steps identical ({} not verifiable: inputs missing from the log)",
            self.identical, self.unverifiable
        )?;
        for (id, n, last) in &self.by_battery {
            match last {
                Some(last) => write!(
                    f,
                    "\n  battery {id}: {n} steps identical, up to tick {last}"
                )?,
                None => write!(f, "\n  battery {id}: no step verified")?,
            }
        }
        Ok(())
    }
}

/// One recorded agent step's inputs and outputs.
#[derive(Default)]
struct Recorded {
    setpoint: Option<SetpointMsg>,
    applied: Vec<AppliedRef>,
    telemetry_parts: u32,
    funnel_ratio: Option<[f64; 2]>,
    wire: Vec<EdgeMsg>,
    events: Vec<AgentEventMsg>,
}

/// One agent process: its pid (0: the log starts without its announcement) and its
/// recorded steps by tick.
type Process = (u32, BTreeMap<u64, Recorded>);

/// Per agent, its processes in the order they announced themselves.
#[derive(Default)]
struct Processes {
    by_agent: BTreeMap<u32, Vec<Process>>,
}

impl Processes {
    /// A ready announcement: a new process if the pid is new.
    fn announced(&mut self, id: u32, pid: u32) {
        let list = self.by_agent.entry(id).or_default();
        if list.last().is_none_or(|(p, _)| *p != pid) {
            list.push((pid, BTreeMap::new()));
        }
    }
    /// The current process's step at `tick`.
    fn step(&mut self, id: u32, tick: u64) -> &mut Recorded {
        let list = self.by_agent.entry(id).or_default();
        if list.is_empty() {
            list.push((0, BTreeMap::new()));
        }
        let last = list.len() - 1;
        list[last].1.entry(tick).or_default()
    }
}

type EdgeKey = (u32, u32, u32, u64, u8, u8);

fn edge_key(e: &EdgeMsg) -> EdgeKey {
    (
        e.header.sender,
        e.to,
        e.exchange,
        e.header.tick,
        e.estimator,
        e.kind,
    )
}

fn bits(x: f64) -> String {
    format!("{x:?} (0x{:016x})", x.to_bits())
}

/// Compares one field; records the first divergence.
struct Compare<'a> {
    tick: u64,
    agent: u32,
    out: &'a mut Option<Divergence>,
}

impl Compare<'_> {
    fn f64(&mut self, field: &str, recorded: f64, replayed: f64) {
        if recorded.to_bits() != replayed.to_bits() {
            self.differ(field, bits(recorded), bits(replayed));
        }
    }
    fn int(&mut self, field: &str, recorded: u64, replayed: u64) {
        if recorded != replayed {
            self.differ(field, recorded.to_string(), replayed.to_string());
        }
    }
    fn differ(&mut self, field: &str, recorded: String, replayed: String) {
        if self.out.is_none() {
            *self.out = Some(Divergence {
                tick: self.tick,
                agent: self.agent,
                field: field.into(),
                recorded,
                replayed,
            });
        }
    }
    /// Compares two messages of a recorded type field by field, by their schema
    /// (every field, so a new field is compared without new code).
    fn message<T: Ros2Message>(&mut self, what: &str, rec: &T, rep: &T) -> Result<()> {
        let fields = T::fields();
        let decode = |m: &T| -> Result<Vec<(String, String)>> {
            let mut out = Vec::new();
            flatten(&decode_with_schema(&encode(m)?, &fields)?, "", &mut out);
            Ok(out)
        };
        for ((name, a), (_, b)) in decode(rec)?.into_iter().zip(decode(rep)?) {
            // `{:?}` of a float is its shortest exact form: equal text, equal bits.
            if a != b {
                self.differ(&format!("{what} {name}"), a, b);
            }
        }
        Ok(())
    }
}

/// Re-executes every recorded agent step of the log.
pub fn verify(log: &Log) -> Result<Verification> {
    let v = scenario_of(log)?;
    let recording = Recording::of(log)?;
    let mut tally = Tally::default();
    let mut divergences: Vec<Divergence> = Vec::new();
    for (&id, list) in &recording.processes.by_agent {
        // Each agent is re-executed on its own recorded inputs, so agents are
        // independent: the earliest divergence over all of them is reported.
        let config = AgentConfig::from_scenario(&v, id)
            .map_err(|e| anyhow!("battery {id} of the log: {e}"))?;
        for (_, steps) in list {
            if let Some(d) = recording.replay_process(id, &config, steps, &mut tally)? {
                divergences.push(d);
                break;
            }
        }
    }
    Ok(Verification {
        identical: tally.identical,
        unverifiable: tally.unverifiable,
        divergence: divergences.into_iter().min_by_key(|d| (d.tick, d.agent)),
        by_battery: tally.by_battery(&v.ids),
        ticks_planned: v.scenario.time.ticks(),
    })
}

/// What the log recorded, indexed for the replay: the plant measurements by
/// (battery, tick), the edge samples by their key, and each agent process's steps.
struct Recording {
    measurements: HashMap<(u32, u64), MeasurementMsg>,
    edges: HashMap<EdgeKey, EdgeMsg>,
    processes: Processes,
}

/// The counts a replay adds up over the agents' steps.
#[derive(Default)]
struct Tally {
    identical: u64,
    unverifiable: u64,
    /// Per battery: its steps re-executed identical and the last tick among them.
    verified: BTreeMap<u32, (u64, Option<u64>)>,
}

impl Tally {
    /// One step of battery `id` at `tick` re-executed with every output identical.
    fn count_identical(&mut self, id: u32, tick: u64) {
        self.identical += 1;
        let b = self.verified.entry(id).or_default();
        b.0 += 1;
        b.1 = Some(b.1.map_or(tick, |t: u64| t.max(tick)));
    }

    /// [`Verification::by_battery`], for the scenario's batteries in file order.
    fn by_battery(&self, ids: &[u32]) -> Vec<(u32, u64, Option<u64>)> {
        ids.iter()
            .map(|&id| {
                let (n, last) = self.verified.get(&id).copied().unwrap_or_default();
                (id, n, last)
            })
            .collect()
    }
}

impl Recording {
    /// Reads the measurement, setpoint, telemetry, edge and agent-event channels
    /// of the log into steps.
    fn of(log: &Log) -> Result<Recording> {
        let mut measurements: HashMap<(u32, u64), MeasurementMsg> = HashMap::new();
        let mut edges: HashMap<EdgeKey, EdgeMsg> = HashMap::new();
        let mut processes = Processes::default();
        for m in &log.messages {
            let topic = m.topic.as_str();
            let channel = Channel::parse(topic);
            if let Some(Channel::Measurement(id)) = channel {
                let msg: MeasurementMsg = decode(&m.data, topic)?;
                measurements.insert((id, msg.header.tick), msg);
            } else if channel == Some(Channel::Setpoint) {
                let s: SetpointMsg = decode(&m.data, topic)?;
                let id = s.header.sender;
                if s.ready != 0 {
                    processes.announced(id, s.pid);
                } else {
                    processes.step(id, s.header.tick).setpoint = Some(s);
                }
            } else if channel == Some(Channel::Telemetry) {
                let t: TelemetryMsg = decode(&m.data, topic)?;
                let n = (t.applied_count as usize).min(t.applied.len());
                let r = processes.step(t.header.sender, t.header.tick);
                r.applied.extend_from_slice(&t.applied[..n]);
                r.telemetry_parts += 1;
                r.funnel_ratio = Some(t.local_funnel_ratio);
            } else if let Some(Channel::Edge(_)) = channel {
                let e: EdgeMsg = decode(&m.data, topic)?;
                edges.insert(edge_key(&e), e);
                processes.step(e.header.sender, e.header.tick).wire.push(e);
            } else if channel == Some(Channel::AgentEvent) {
                let e: AgentEventMsg = decode(&m.data, topic)?;
                processes
                    .step(e.header.sender, e.header.tick)
                    .events
                    .push(e);
            }
        }
        Ok(Recording {
            measurements,
            edges,
            processes,
        })
    }

    /// Re-executes one process of agent `id` on a fresh [`StepDriver`], step by
    /// step in tick order, until its first divergence (returned) or the first
    /// step without all its inputs (it and every later step: unverifiable).
    fn replay_process(
        &self,
        id: u32,
        config: &AgentConfig,
        steps: &BTreeMap<u64, Recorded>,
        tally: &mut Tally,
    ) -> Result<Option<Divergence>> {
        let mut driver = StepDriver::new(config.clone());
        for (&tick, r) in steps {
            let Some(recorded) = r.setpoint else {
                continue; // edge messages or events without a step: none alone
            };
            let Some((m, inbox)) = self.inputs(id, tick, r, &recorded)? else {
                // Without all inputs this process cannot be followed further.
                tally.unverifiable += steps.range(tick..).count() as u64;
                break;
            };
            driver.step(tick, m.header.sim_time, m.measurement(), m.links_up, &inbox);
            let mut first: Option<Divergence> = None;
            let mut c = Compare {
                tick,
                agent: id,
                out: &mut first,
            };
            c.outputs(&recorded, r, &driver)?;
            if first.is_some() {
                return Ok(first);
            }
            tally.count_identical(id, tick);
        }
        Ok(None)
    }

    /// The inputs of agent `id`'s step at `tick`: its plant measurement and the
    /// edge messages it applied, in the order it reported them (`None`: one is
    /// missing from the log, or the telemetry reporting them is incomplete).
    fn inputs(
        &self,
        id: u32,
        tick: u64,
        r: &Recorded,
        recorded: &SetpointMsg,
    ) -> Result<Option<(&MeasurementMsg, Vec<EdgeMessage>)>> {
        let measurement = self.measurements.get(&(id, tick));
        let complete_inputs =
            r.telemetry_parts > 0 && r.applied.len() == recorded.messages_applied as usize;
        let (Some(m), true) = (measurement, complete_inputs) else {
            return Ok(None);
        };
        let mut inbox = Vec::with_capacity(r.applied.len());
        let mut missing = false;
        for a in &r.applied {
            match self
                .edges
                .get(&(a.from, id, a.exchange, a.wire_tick, a.estimator, a.kind))
            {
                Some(e) => inbox.push(e.to_message().with_context(|| {
                    format!("an edge sample agent {id} applied at tick {tick}")
                })?),
                None => missing = true,
            }
        }
        Ok((!missing).then_some((m, inbox)))
    }
}

impl Compare<'_> {
    /// Compares a step's recorded outputs with the driver's: the setpoint, the
    /// local funnel ratios, the edge messages put on the wire and the events.
    fn outputs(&mut self, recorded: &SetpointMsg, r: &Recorded, driver: &StepDriver) -> Result<()> {
        let out = &driver.out;
        self.f64("setpoint power", recorded.power, out.setpoint.power);
        self.f64(
            "setpoint power_estimate",
            recorded.power_estimate,
            out.setpoint.power_estimate,
        );
        self.f64(
            "setpoint soc_estimate",
            recorded.soc_estimate,
            out.setpoint.soc_estimate,
        );
        for (e, name) in ["power", "soc"].iter().enumerate() {
            self.f64(
                &format!("setpoint h_tilde_rate[{name}]"),
                recorded.h_tilde_rate[e],
                out.telemetry[e].h_tilde_rate,
            );
            if let Some(ratio) = r.funnel_ratio {
                self.f64(
                    &format!("telemetry local_funnel_ratio[{name}]"),
                    ratio[e],
                    out.telemetry[e].local_funnel_ratio,
                );
            }
        }
        self.int(
            "edge messages sent",
            r.wire.len() as u64,
            driver.wire.len() as u64,
        );
        for (i, (rec, rep)) in r.wire.iter().zip(&driver.wire).enumerate() {
            let rep = EdgeMsg::from_message(rep, rec.header);
            self.message(&format!("edge message {i}"), rec, &rep)?;
        }
        self.int(
            "agent events",
            r.events.len() as u64,
            out.events.len() as u64,
        );
        for (i, (rec, rep)) in r.events.iter().zip(&out.events).enumerate() {
            let rep = AgentEventMsg::from_event(rep, rec.header);
            self.message(&format!("event {i}"), rec, &rep)?;
        }
        Ok(())
    }
}
