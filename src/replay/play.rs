//! `replay play`: republishes a recorded run onto iceoryx2, into a namespace of its
//! own, with the original relative timing (receive times of the log), scaled by
//! `speed`, or as fast as possible — so a live agent, a second recorder or any
//! iceoryx2 tool can consume a recorded run. Measurements also ring their agent's
//! wake-up and setpoints the plant's, as the live processes do. `exclude` leaves
//! out everything an agent sent, so a live agent of that id can take its place.

use crate::replay::{decode, scenario_of};
use anyhow::Result;
use bess_bus::{
    self as ipc, edge_readers, AgentEventMsg, Channel, EdgeMsg, Ipc, MeasurementMsg, Namespace,
    PlantTickMsg, RecorderStatusMsg, SetpointMsg, TelemetryMsg,
};
use bess_recorder::Log;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// A measurement publisher and the wake-up of the agent it feeds.
type MeasurementPort = (Publisher<Ipc, MeasurementMsg, ()>, Notifier<Ipc>);

pub struct PlayOptions<'a> {
    pub run_id: &'a str,
    /// Playback speed: 1 = as recorded, 2 = twice as fast; `None`: as fast as possible.
    pub speed: Option<f64>,
    /// Agents whose own messages are not played.
    pub exclude: &'a [u32],
    /// Wait this long for subscribers before the first sample.
    pub lead_in: Duration,
}

/// What one play did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlayStats {
    pub published: u64,
    pub skipped: u64,
    pub wall_s: f64,
    /// The log's own span (last − first receive time), s.
    pub recorded_s: f64,
}

/// Publishes the log; returns what it did.
pub fn play(log: &Log, o: &PlayOptions) -> Result<PlayStats> {
    let v = scenario_of(log)?;
    let ns = Namespace::of_run(o.run_id, v)?;
    let node = ns.node("bess_play")?;
    let mut measurements: HashMap<u32, MeasurementPort> = HashMap::new();
    let mut edges: HashMap<u32, Publisher<Ipc, EdgeMsg, ()>> = HashMap::new();
    for &id in &v.ids {
        measurements.insert(
            id,
            (
                ns.publisher(&node, Channel::Measurement(id))?,
                ns.wake_notifier(&node, Wake::Agent(id))?,
            ),
        );
        if !o.exclude.contains(&id) {
            edges.insert(id, ns.publisher(&node, Channel::Edge(id))?);
        }
    }
    let setpoints = ns.publisher(&node, Channel::Setpoint)?;
    let plant_wake = ns.wake_notifier(&node, Wake::Plant)?;
    let events = ns.publisher(&node, Channel::AgentEvent)?;
    let telemetry = ns.publisher(&node, Channel::Telemetry)?;
    let ticks = ns.publisher(&node, Channel::PlantTick)?;
    let status = ns.publisher(&node, Channel::RecorderStatus)?;
    std::thread::sleep(o.lead_in);

    let first = log.messages.first().map_or(0, |m| m.log_time);
    let last = log.messages.last().map_or(0, |m| m.log_time);
    let mut stats = PlayStats {
        recorded_s: last.saturating_sub(first) as f64 / 1e9,
        ..Default::default()
    };
    let excluded = |sender: u32| o.exclude.contains(&sender);
    let started = Instant::now();
    for m in &log.messages {
        if node.wait(Duration::ZERO).is_err() {
            break; // SIGINT/SIGTERM
        }
        if let Some(speed) = o.speed {
            let due =
                Duration::from_secs_f64(m.log_time.saturating_sub(first) as f64 / 1e9 / speed);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let topic = m.topic.as_str();
        let sent = match Channel::parse(topic) {
            Some(Channel::Measurement(id)) => match measurements.get(&id) {
                Some((p, wake)) => {
                    ipc::send(p, decode::<MeasurementMsg>(&m.data, topic)?)?;
                    let _ = wake.notify();
                    true
                }
                None => false,
            },
            Some(Channel::Edge(id)) => match edges.get(&id) {
                Some(p) => {
                    ipc::send(p, decode::<EdgeMsg>(&m.data, topic)?)?;
                    true
                }
                None => false,
            },
            Some(Channel::Setpoint) => {
                let s: SetpointMsg = decode(&m.data, topic)?;
                if excluded(s.header.sender) {
                    false
                } else {
                    ipc::send(&setpoints, s)?;
                    let _ = plant_wake.notify();
                    true
                }
            }
            Some(Channel::AgentEvent) => {
                let e: AgentEventMsg = decode(&m.data, topic)?;
                !excluded(e.header.sender) && ipc::send(&events, e).is_ok()
            }
            Some(Channel::Telemetry) => {
                let t: TelemetryMsg = decode(&m.data, topic)?;
                !excluded(t.header.sender) && ipc::send(&telemetry, t).is_ok()
            }
            Some(Channel::PlantTick) => {
                ipc::send(&ticks, decode::<PlantTickMsg>(&m.data, topic)?)?;
                true
            }
            Some(Channel::RecorderStatus) => {
                ipc::send(&status, decode::<RecorderStatusMsg>(&m.data, topic)?)?;
                true
            }
            // Supervision is the launcher's and the plant's conversation of that run.
            Some(
                Channel::Supervision
                | Channel::RecorderProgress
                | Channel::LiveStats
                | Channel::LiveFunnels,
            )
            | None => false,
        };
        if sent {
            stats.published += 1;
        } else {
            stats.skipped += 1;
        }
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    Ok(stats)
}
