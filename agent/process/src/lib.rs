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
use bess_bus::{
    self as ipc, AgentEventMsg, AppliedRef, Channel, EdgeMsg, Header, MeasurementMsg, Namespace,
    SetpointMsg, TelemetryMsg, Wake, APPLIED_PER_SAMPLE,
};
use bess_config::ValidScenario;
use bess_run::process::controls::Controls;
use bess_run::{exit, Mode};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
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

/// The agent's iceoryx2 ports.
struct Ports {
    node: iceoryx2::node::Node<ipc::Ipc>,
    measurements: Subscriber<ipc::Ipc, MeasurementMsg, ()>,
    wake: iceoryx2::port::listener::Listener<ipc::Ipc>,
    setpoints: Publisher<ipc::Ipc, SetpointMsg, ()>,
    events: Publisher<ipc::Ipc, AgentEventMsg, ()>,
    plant: iceoryx2::port::notifier::Notifier<ipc::Ipc>,
    edges_out: Publisher<ipc::Ipc, EdgeMsg, ()>,
    telemetry: Publisher<ipc::Ipc, TelemetryMsg, ()>,
    /// The neighbours' edge services.
    edges_in: Vec<Subscriber<ipc::Ipc, EdgeMsg, ()>>,
}

impl Ports {
    fn open(o: &AgentOptions, neighbours: &[u32]) -> Result<Ports> {
        let ns = Namespace::of_run(o.run_id, o.scenario)?;
        let node = ns.node(&format!("bess_agent_{}", o.id))?;
        Ok(Ports {
            measurements: ns.subscriber(&node, Channel::Measurement(o.id))?,
            wake: ns.wake_listener(&node, Wake::Agent(o.id))?,
            setpoints: ns.publisher(&node, Channel::Setpoint)?,
            events: ns.publisher(&node, Channel::AgentEvent)?,
            plant: ns.wake_notifier(&node, Wake::Plant)?,
            edges_out: ns.publisher(&node, Channel::Edge(o.id))?,
            telemetry: ns.publisher(&node, Channel::Telemetry)?,
            edges_in: neighbours
                .iter()
                .map(|&p| ns.subscriber(&node, Channel::Edge(p)))
                .collect::<Result<Vec<_>>>()?,
            node,
        })
    }

    fn wake_plant(&self) -> Result<()> {
        self.plant
            .notify()
            .map(|_| ())
            .map_err(|e| anyhow::anyhow!("notify plant: {e:?}"))
    }
}

/// The services an agent publishes on, each with its own sequence so that a
/// reader can count gaps (lost samples).
#[derive(Clone, Copy)]
enum Service {
    Setpoint,
    Edge,
    Event,
    Telemetry,
}

/// The headers of one agent's samples.
struct Headers {
    sender: u32,
    seqs: [u64; 4],
}

impl Headers {
    fn next(&mut self, service: Service, tick: u64, time: f64) -> Header {
        let seq = &mut self.seqs[service as usize];
        *seq += 1;
        Header {
            sender: self.sender,
            seq: *seq,
            tick,
            sim_time: time,
            send_stamp_ns: bess_run::monotonic_ns(),
            ..Default::default()
        }
    }
}

/// The edge messages an agent has received and not yet applied.
#[derive(Default)]
struct Inbox {
    /// What this tick's step applies.
    due: Vec<EdgeMessage>,
    /// The same, as telemetry reports them.
    applied: Vec<AppliedRef>,
    /// Messages put on the wire at this agent's current tick or later (by a faster
    /// neighbour), keyed by that wire tick.
    early: Vec<(u64, EdgeMessage)>,
}

impl Inbox {
    /// Everything put on the wire before `tick`, for the step of `tick` (the
    /// ordering rule; the wire tick is the header's, which a lossy link may delay).
    fn collect(
        &mut self,
        me: u32,
        tick: u64,
        edges_in: &[Subscriber<ipc::Ipc, EdgeMsg, ()>],
    ) -> Result<()> {
        self.due.clear();
        self.applied.clear();
        let (due, applied) = (&mut self.due, &mut self.applied);
        self.early.retain(|(wire, x)| {
            let now = *wire < tick;
            if now {
                due.push(*x);
                applied.push(applied_ref(*wire, x));
            }
            !now
        });
        for sub in edges_in {
            while let Some(s) = sub
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                let msg = s.payload().to_message().with_context(|| {
                    format!("an edge sample from agent {}", s.payload().header.sender)
                })?;
                if msg.to != me {
                    continue;
                }
                let wire = s.payload().header.tick;
                if wire < tick {
                    self.due.push(msg);
                    self.applied.push(applied_ref(wire, &msg));
                } else {
                    self.early.push((wire, msg));
                }
            }
        }
        Ok(())
    }
}

/// One agent process: its ports, its step driver and what it has received.
struct AgentLoop {
    id: u32,
    ports: Ports,
    driver: StepDriver,
    headers: Headers,
    inbox: Inbox,
    controls: bess_run::process::controls::InForce,
    /// Whether a step ran (until then the agent announces it is ready).
    stepped: bool,
}

/// Runs the agent until the plant says stop; returns the process exit code.
pub fn run(o: AgentOptions) -> Result<u8> {
    let config = AgentConfig::from_scenario(o.scenario, o.id)
        .with_context(|| format!("battery {}", o.id))?;
    let ports = Ports::open(&o, &config.neighbours)?;
    let controls = o.controls.apply(&format!("bess-agent {}", o.id));
    let mut agent = AgentLoop {
        id: o.id,
        ports,
        driver: StepDriver::new(config),
        headers: Headers {
            sender: o.id,
            seqs: [0; 4],
        },
        inbox: Inbox::default(),
        controls,
        stepped: false,
    };
    // Announce readiness until the first measurement arrives (the plant may not be
    // subscribed yet when the first announcement goes out).
    let mut announced: Option<Instant> = None;
    let mut pending: Vec<MeasurementMsg> = Vec::new();
    let mut last_heard = Instant::now();
    loop {
        if agent.ports.node.wait(Duration::ZERO).is_err() {
            return Ok(exit::TERMINATED);
        }
        if !agent.stepped && announced.is_none_or(|t| t.elapsed() > Duration::from_millis(50)) {
            agent.announce_ready()?;
            announced = Some(Instant::now());
        }
        agent.take_measurements(&mut pending)?;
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
            agent.step(m)?;
        }
    }
}

impl AgentLoop {
    /// The ready announcement: pid and real-time controls, before tick 0.
    fn announce_ready(&mut self) -> Result<()> {
        let msg = SetpointMsg {
            header: self.headers.next(Service::Setpoint, 0, 0.0),
            ready: 1,
            pid: std::process::id(),
            controls_requested: self.controls.requested,
            controls_granted: self.controls.granted,
            ..Default::default()
        };
        ipc::send(&self.ports.setpoints, msg)?;
        self.ports.wake_plant()
    }

    /// Waits for the plant's wake-up, then takes every measurement waiting.
    fn take_measurements(&mut self, pending: &mut Vec<MeasurementMsg>) -> Result<()> {
        let _ = self
            .ports
            .wake
            .timed_wait(|_| {}, Duration::from_millis(20));
        pending.clear();
        while let Some(sample) = self
            .ports
            .measurements
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            pending.push(*sample.payload());
        }
        Ok(())
    }

    /// One tick: the edge messages due, the step, and what it sends — edge
    /// messages, events, the setpoint (then the plant's wake-up), and telemetry.
    fn step(&mut self, m: &MeasurementMsg) -> Result<()> {
        let (tick, time) = (m.header.tick, m.header.sim_time);
        self.inbox.collect(self.id, tick, &self.ports.edges_in)?;
        let started = bess_run::monotonic_ns();
        self.driver
            .step(tick, time, m.measurement(), m.links_up, &self.inbox.due);
        let compute_ns = bess_run::monotonic_ns() - started;
        self.stepped = true;
        for msg in &self.driver.wire {
            let h = self.headers.next(Service::Edge, tick, time);
            ipc::send(&self.ports.edges_out, EdgeMsg::from_message(msg, h))?;
        }
        for e in &self.driver.out.events {
            let h = self.headers.next(Service::Event, tick, time);
            ipc::send(&self.ports.events, AgentEventMsg::from_event(e, h))?;
        }
        let out = &self.driver.out;
        let s = out.setpoint;
        let setpoint = SetpointMsg {
            header: self.headers.next(Service::Setpoint, tick, time),
            power: s.power,
            power_estimate: s.power_estimate,
            soc_estimate: s.soc_estimate,
            h_tilde_rate: [out.telemetry[0].h_tilde_rate, out.telemetry[1].h_tilde_rate],
            messages_applied: self.inbox.due.len() as u32,
            ..Default::default()
        };
        ipc::send(&self.ports.setpoints, setpoint)?;
        self.ports.wake_plant()?;
        // Telemetry after the setpoint, off the plant's critical path.
        self.publish_telemetry(tick, time, compute_ns)
    }

    /// The step's telemetry, in as many parts as its applied messages need.
    fn publish_telemetry(&mut self, tick: u64, time: f64, compute_ns: u64) -> Result<()> {
        let applied = &self.inbox.applied;
        let ratio = [
            self.driver.out.telemetry[0].local_funnel_ratio,
            self.driver.out.telemetry[1].local_funnel_ratio,
        ];
        let parts = applied.len().div_ceil(APPLIED_PER_SAMPLE).max(1);
        for part in 0..parts {
            let lo = (part * APPLIED_PER_SAMPLE).min(applied.len());
            let chunk = &applied[lo..(lo + APPLIED_PER_SAMPLE).min(applied.len())];
            let mut t = TelemetryMsg {
                header: self.headers.next(Service::Telemetry, tick, time),
                local_funnel_ratio: ratio,
                compute_ns: if part == 0 { compute_ns } else { 0 },
                part: part as u32,
                applied_count: chunk.len() as u32,
                ..Default::default()
            };
            t.applied[..chunk.len()].copy_from_slice(chunk);
            ipc::send(&self.ports.telemetry, t)?;
        }
        Ok(())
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
