//! `bess-agent`: one battery agent as a process. Per tick: wait for the plant's
//! wake-up, take the measurement, drain the neighbours' edge samples sent before
//! this tick, step the pure [`bess_agent::Agent`] through its [`StepDriver`],
//! publish edge samples (only what the triggers produced), agent events and the
//! setpoint, wake the plant, and publish the step's telemetry.
//!
//! `main.rs` parses the flags and calls [`run`]; everything here is the process's
//! wiring to iceoryx2 and clocks, none of its math.

use anyhow::{Context, Result};
use bess_agent::{AgentConfig, EdgeMessage, StepDriver};
use bess_agent_wire::{AgentEventWire, EdgeWire, MeasurementWire};
use bess_bus::process::controls::Controls;
use bess_bus::{
    self as ipc, exit, AgentEventMsg, AppliedRef, Channel, EdgeMsg, Header, MeasurementMsg, Mode,
    Namespace, SetpointMsg, TelemetryMsg, Wake, APPLIED_PER_SAMPLE,
};
use bess_config::ValidScenario;
use std::time::{Duration, Instant};

pub struct AgentOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub id: u32,
    pub run_id: &'a str,
    pub mode: Mode,
    /// Give up (exit code [`exit::PLANT_LOST`]) when no measurement came for this long.
    pub plant_deadline: Duration,
    pub controls: Controls,
}

/// Runs the agent until the plant says stop; returns the process exit code.
pub fn run(o: AgentOptions) -> Result<u8> {
    let v = o.scenario;
    let config =
        AgentConfig::from_scenario(v, o.id).with_context(|| format!("battery {}", o.id))?;
    let neighbours = config.neighbours.clone();
    let mut driver = StepDriver::new(config);
    let ns = Namespace::of_run(o.run_id, v)?;
    let node = ns.node(&format!("bess_agent_{}", o.id))?;
    let measurements = ns.subscriber::<MeasurementMsg, _>(&node, Channel::Measurement(o.id))?;
    let wake = ns.wake_listener(&node, Wake::Agent(o.id))?;
    let setpoints = ns.publisher(&node, Channel::Setpoint)?;
    let events = ns.publisher(&node, Channel::AgentEvent)?;
    let plant = ns.wake_notifier(&node, Wake::Plant)?;
    let edges_out = ns.publisher(&node, Channel::Edge(o.id))?;
    let telemetry = ns.publisher(&node, Channel::Telemetry)?;
    let in_force = o.controls.apply(&format!("bess-agent {}", o.id));
    let mut applied: Vec<AppliedRef> = Vec::new();
    let edges_in = neighbours
        .iter()
        .map(|&p| ns.subscriber::<EdgeMsg, _>(&node, Channel::Edge(p)))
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

    let mut inbox: Vec<EdgeMessage> = Vec::new();
    // Messages put on the wire at this agent's current tick or later (by a faster
    // neighbour), keyed by that wire tick.
    let mut early: Vec<(u64, EdgeMessage)> = Vec::new();
    let mut stepped = false;
    let mut pending: Vec<MeasurementMsg> = Vec::new();
    let mut last_heard = Instant::now();
    loop {
        if node.wait(Duration::ZERO).is_err() {
            return Ok(exit::TERMINATED);
        }
        if !stepped && announced.is_none_or(|t| t.elapsed() > Duration::from_millis(50)) {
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
        // After a stall, every pending measurement is stepped in order, in realtime
        // too: the estimators integrate one fixed step per tick, so a skipped tick
        // would put them behind the plant's time, and the exchange protocol's apply
        // ticks would pass unapplied. A step costs well under a microsecond; the
        // plant uses the newest setpoint.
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
                    let msg = s.payload().to_message().with_context(|| {
                        format!("an edge sample from agent {}", s.payload().header.sender)
                    })?;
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
            let started = ipc::monotonic_ns();
            driver.step(tick, m.header.sim_time, m.measurement(), m.links_up, &inbox);
            let compute_ns = ipc::monotonic_ns() - started;
            stepped = true;
            let out = &driver.out;
            for msg in &driver.wire {
                ipc::send(
                    &edges_out,
                    EdgeMsg::from_message(msg, header(EDGE, tick, m.header.sim_time)),
                )?;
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
