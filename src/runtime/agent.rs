//! `bess-agent`: one battery agent as a process. Per tick: wait for the plant's
//! wake-up, take the measurement, drain the neighbours' edge samples sent before
//! this tick, step the pure [`Agent`], publish edge samples (only what the
//! triggers produced), agent events and the setpoint, and wake the plant.

use super::{exit, Mode};
use crate::ipc::{
    self, AgentEventMsg, AppliedRef, EdgeMsg, Header, MeasurementMsg, Namespace, SetpointMsg,
    TelemetryMsg, APPLIED_PER_SAMPLE,
};
use anyhow::{Context, Result};
use bess_agent::{Agent, AgentConfig, EdgeMessage, LinkChange, Measurement, StepInput, StepOutput};
use bess_config::ValidScenario;
use std::time::{Duration, Instant};

pub struct AgentOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub id: u32,
    pub run_id: &'a str,
    pub mode: Mode,
    /// Give up (exit code [`exit::PLANT_LOST`]) when no measurement came for this long.
    pub plant_deadline: Duration,
    pub controls: super::controls::Controls,
}

/// Link changes from the plant's link mask: the diff against the previous tick, or,
/// for an agent (re)started mid-run, the full state of every link.
fn link_changes(neighbours: &[u32], prev: Option<u64>, now: u64, out: &mut Vec<LinkChange>) {
    out.clear();
    for &peer in neighbours {
        let bit = 1u64 << (peer - 1);
        let up = now & bit != 0;
        match prev {
            Some(p) if (p & bit != 0) == up => {}
            _ => out.push(if up {
                LinkChange::Up { peer }
            } else {
                LinkChange::Down { peer }
            }),
        }
    }
}

/// Runs the agent until the plant says stop; returns the process exit code.
pub fn run(o: AgentOptions) -> Result<u8> {
    let v = o.scenario;
    let config =
        AgentConfig::from_scenario(v, o.id).with_context(|| format!("battery {}", o.id))?;
    let neighbours = config.neighbours.clone();
    let mut agent = Agent::new(config);
    let ns = Namespace::new(o.run_id, v.len())?;
    let node = ns.node(&format!("bess_agent_{}", o.id))?;
    let measurements = ns.measurement_subscriber(&node, o.id)?;
    let wake = ns.wake_listener(&node, Some(o.id))?;
    let setpoints = ns.setpoint_publisher(&node)?;
    let events = ns.event_publisher(&node)?;
    let plant = ns.wake_notifier(&node, None)?;
    let edges_out = ns.edge_publisher(&node, o.id, neighbours.len() + 1)?;
    let telemetry = ns.telemetry_publisher(&node)?;
    let in_force = o.controls.apply(&format!("bess-agent {}", o.id));
    let mut applied: Vec<AppliedRef> = Vec::new();
    let edges_in = neighbours
        .iter()
        .map(|&p| {
            let deg = v.index_of(p).map_or(0, |j| v.graph.neighbours(j).len());
            ns.edge_subscriber(&node, p, deg + 1)
        })
        .collect::<Result<Vec<_>>>()?;

    // One sequence per service, so a reader can count gaps (lost samples).
    const SETPOINT: usize = 0;
    const EDGE: usize = 1;
    const EVENT: usize = 2;
    const TELEMETRY: usize = 3;
    let mut seqs = [0u64; 4];
    let mut header = |service: usize, tick: u64, time: f64| {
        seqs[service] += 1;
        Header {
            sender: o.id,
            seq: seqs[service],
            tick,
            sim_time: time,
            send_stamp_ns: ipc::monotonic_ns(),
            ..Default::default()
        }
    };
    // Announce readiness until the first measurement arrives (the plant may not be
    // subscribed yet when the first announcement goes out).
    let mut announced: Option<Instant> = None;

    let mut out = StepOutput::default();
    let mut inbox: Vec<EdgeMessage> = Vec::new();
    // Messages put on the wire at this agent's current tick or later (by a faster
    // neighbour), keyed by that wire tick.
    let mut early: Vec<(u64, EdgeMessage)> = Vec::new();
    let mut delayed: Vec<(u64, EdgeMessage)> = Vec::new();
    let mut links = Vec::new();
    let mut prev_mask: Option<u64> = None;
    let mut pending: Vec<MeasurementMsg> = Vec::new();
    let mut last_heard = Instant::now();
    loop {
        if node.wait(Duration::ZERO).is_err() {
            return Ok(exit::TERMINATED);
        }
        if prev_mask.is_none() && announced.is_none_or(|t| t.elapsed() > Duration::from_millis(50))
        {
            ipc::send(
                &setpoints,
                SetpointMsg {
                    header: header(SETPOINT, 0, 0.0),
                    ready: 1,
                    pid: std::process::id(),
                    controls_requested: in_force.requested,
                    controls_granted: in_force.granted,
                    ..Default::default()
                },
            )?;
            plant
                .notify()
                .map_err(|e| anyhow::anyhow!("notify plant: {e:?}"))?;
            announced = Some(Instant::now());
        }
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(20));
        pending.clear();
        while let Some(sample) = measurements
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            pending.push(*sample.payload());
        }
        if pending.is_empty() {
            if last_heard.elapsed() > o.plant_deadline {
                eprintln!(
                    "bess-agent {}: no measurement from the plant for {:?}; stopping",
                    o.id, o.plant_deadline
                );
                return Ok(exit::PLANT_LOST);
            }
            continue;
        }
        last_heard = Instant::now();
        if o.mode == Mode::Realtime {
            // Late: only the newest measurement matters.
            let newest = pending[pending.len() - 1];
            pending.clear();
            pending.push(newest);
        }
        for m in pending.iter() {
            if m.stop != 0 {
                return Ok(exit::OK);
            }
            let tick = m.header.tick;
            // Messages put on the wire before this tick are applied now (the ordering
            // rule; the wire tick is the header's, which a lossy link may delay).
            inbox.clear();
            applied.clear();
            early.retain(|(wire, x)| {
                let due = *wire < tick;
                if due {
                    inbox.push(*x);
                    applied.push(applied_ref(*wire, x));
                }
                !due
            });
            for sub in &edges_in {
                while let Some(s) = sub
                    .receive()
                    .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
                {
                    let msg = s.payload().to_message();
                    if msg.to != o.id {
                        continue;
                    }
                    let wire = s.payload().header.tick;
                    if wire < tick {
                        inbox.push(msg);
                        applied.push(applied_ref(wire, &msg));
                    } else {
                        early.push((wire, msg));
                    }
                }
            }
            if prev_mask.is_none() && tick == 0 {
                // Started with the run: every link up, as `Agent::new` assumes.
                prev_mask = Some(neighbours.iter().fold(0, |m, &p| m | 1u64 << (p - 1)));
            }
            link_changes(&neighbours, prev_mask, m.links_up, &mut links);
            prev_mask = Some(m.links_up);
            let input = StepInput {
                tick,
                time: m.header.sim_time,
                measurement: Measurement {
                    soc: m.soc,
                    load: m.load,
                    connected: m.connected != 0,
                    average_load: m.average_load,
                },
                links: &links,
                inbox: &inbox,
            };
            let started = ipc::monotonic_ns();
            agent.step(&input, &mut out);
            let compute_ns = ipc::monotonic_ns() - started;
            // Lossy links: the transport's verdict decides when (and how often) a
            // message goes on the wire; delayed ones wait in this process.
            for (msg, v) in out.messages.iter().zip(&out.verdicts) {
                for _ in 0..v.copies {
                    delayed.push((tick + v.delay_ticks, *msg));
                }
            }
            let mut i = 0;
            while i < delayed.len() {
                if delayed[i].0 <= tick {
                    let (_, msg) = delayed.remove(i);
                    ipc::send(
                        &edges_out,
                        EdgeMsg::from_message(&msg, header(EDGE, tick, m.header.sim_time)),
                    )?;
                } else {
                    i += 1;
                }
            }
            for e in &out.events {
                ipc::send(
                    &events,
                    AgentEventMsg::from_event(e, header(EVENT, tick, m.header.sim_time)),
                )?;
            }
            let s = out.setpoint;
            ipc::send(
                &setpoints,
                SetpointMsg {
                    header: header(SETPOINT, tick, m.header.sim_time),
                    power: s.power,
                    power_estimate: s.power_estimate,
                    soc_estimate: s.soc_estimate,
                    h_tilde_rate: [out.telemetry[0].h_tilde_rate, out.telemetry[1].h_tilde_rate],
                    messages_applied: inbox.len() as u32,
                    ..Default::default()
                },
            )?;
            plant
                .notify()
                .map_err(|e| anyhow::anyhow!("notify plant: {e:?}"))?;
            // Telemetry after the setpoint, off the plant's critical path.
            let parts = applied.len().div_ceil(APPLIED_PER_SAMPLE).max(1);
            for part in 0..parts {
                let lo = (part * APPLIED_PER_SAMPLE).min(applied.len());
                let chunk = &applied[lo..(lo + APPLIED_PER_SAMPLE).min(applied.len())];
                let mut t = TelemetryMsg {
                    header: header(TELEMETRY, tick, m.header.sim_time),
                    local_funnel_ratio: [
                        out.telemetry[0].local_funnel_ratio,
                        out.telemetry[1].local_funnel_ratio,
                    ],
                    compute_ns: if part == 0 { compute_ns } else { 0 },
                    part: part as u32,
                    applied_count: chunk.len() as u32,
                    ..Default::default()
                };
                t.applied[..chunk.len()].copy_from_slice(chunk);
                ipc::send(&telemetry, t)?;
            }
        }
    }
}

fn applied_ref(wire_tick: u64, m: &EdgeMessage) -> AppliedRef {
    let e = EdgeMsg::from_message(m, Header::default());
    AppliedRef {
        from: m.from,
        exchange: m.seq,
        wire_tick,
        estimator: e.estimator,
        kind: e.kind,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_changes_from_masks() {
        let mut out = Vec::new();
        // Tick-0 start: all up, nothing changes.
        link_changes(&[1, 3], Some(0b101), 0b101, &mut out);
        assert!(out.is_empty());
        link_changes(&[1, 3], Some(0b101), 0b001, &mut out);
        assert_eq!(out, vec![LinkChange::Down { peer: 3 }]);
        // Restarted mid-run: the full state.
        link_changes(&[1, 3], None, 0b100, &mut out);
        assert_eq!(
            out,
            vec![LinkChange::Down { peer: 1 }, LinkChange::Up { peer: 3 }]
        );
    }
}
