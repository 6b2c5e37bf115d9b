//! `bess-recorder`: every sample of a run into one MCAP file. It subscribes to every
//! service (one channel each), stamps log_time = receive time, publish_time = the
//! sender's stamp, sequence = the sender's per-service sequence, counts gaps in
//! those sequences as losses, and flushes at least every 100 ms; SIGINT/SIGTERM
//! finish the file (summary, indexes). MCAP writing allocates and jitters, which is
//! why it lives in its own process, never in the plant or an agent.

use super::exit;
use crate::ipc::{
    self, AgentEventMsg, EdgeMsg, Ipc, MeasurementMsg, Namespace, SetpointMsg, TelemetryMsg,
};
use anyhow::{Context, Result};
use bess_config::ValidScenario;
use bess_recorder::{LogWriter, Ros2Message, WriterOptions};
use iceoryx2::port::subscriber::Subscriber;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::time::Duration;

pub struct RecorderOptions<'a> {
    pub scenario: &'a ValidScenario,
    /// The scenario file's text, attached so a replay needs nothing but the log.
    pub scenario_text: String,
    pub run_id: &'a str,
    pub mode: String,
    pub out: PathBuf,
    /// Where the plant writes report.json; read at the end for `run_result`.
    pub report_dir: Option<PathBuf>,
}

/// Per channel: messages written and sequence gaps (lost samples).
#[derive(Default)]
struct ChannelStats {
    messages: u64,
    lost: u64,
    last_seq: HashMap<u32, u64>,
}

/// What a recorded payload must be.
pub trait Recordable:
    Ros2Message + HasHeader + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static
{
}
impl<
        T: Ros2Message
            + HasHeader
            + std::fmt::Debug
            + iceoryx2::prelude::ZeroCopySend
            + Copy
            + 'static,
    > Recordable for T
{
}

struct Channel<T: Recordable> {
    id: u16,
    topic: String,
    sub: Subscriber<Ipc, T, ()>,
    stats: ChannelStats,
}

fn header_of<T: HasHeader>(m: &T) -> ipc::Header {
    m.header()
}

/// Every payload starts with a [`ipc::Header`].
pub trait HasHeader {
    fn header(&self) -> ipc::Header;
}
macro_rules! has_header {
    ($($t:ty),*) => { $(impl HasHeader for $t { fn header(&self) -> ipc::Header { self.header } })* };
}
has_header!(
    MeasurementMsg,
    SetpointMsg,
    EdgeMsg,
    AgentEventMsg,
    TelemetryMsg
);

impl<T: Recordable> Channel<T> {
    fn open(w: &mut LogWriter, topic: &str, sub: Subscriber<Ipc, T, ()>) -> Result<Self> {
        let id = w.channel::<T>(topic, &BTreeMap::new())?;
        Ok(Channel {
            id,
            topic: topic.into(),
            sub,
            stats: ChannelStats::default(),
        })
    }

    /// Writes everything waiting; returns how many samples it took.
    fn drain(&mut self, w: &mut LogWriter) -> Result<usize> {
        let mut n = 0;
        while let Some(s) = self
            .sub
            .receive()
            .map_err(|e| anyhow::anyhow!("{}: {e:?}", self.topic))?
        {
            let msg = *s.payload();
            let h = header_of(&msg);
            if let Some(last) = self.stats.last_seq.insert(h.sender, h.seq) {
                self.stats.lost += h.seq.saturating_sub(last + 1);
            }
            self.stats.messages += 1;
            w.write(
                self.id,
                h.seq as u32,
                ipc::monotonic_ns(),
                h.send_stamp_ns,
                &msg,
            )?;
            n += 1;
        }
        Ok(n)
    }
}

/// Records until SIGINT/SIGTERM; returns the exit code.
pub fn run(o: RecorderOptions) -> Result<u8> {
    let v = o.scenario;
    let ns = Namespace::new(o.run_id, v.len())?;
    let node = ns.node("bess_recorder")?;
    let mut w = LogWriter::create(&o.out, WriterOptions::default())
        .with_context(|| format!("creating {}", o.out.display()))?;
    let s = &v.scenario;
    w.metadata(
        "run_info",
        BTreeMap::from([
            ("scenario".to_string(), s.name.clone()),
            ("seed".to_string(), s.seed.to_string()),
            (
                "crate_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            (
                "git_commit".to_string(),
                option_env!("BESS_GIT_COMMIT")
                    .unwrap_or("unknown")
                    .to_string(),
            ),
            ("tick_rate_hz".to_string(), s.time.tick_rate_hz.to_string()),
            ("step".to_string(), s.time.step.to_string()),
            ("time_unit".to_string(), "hours".to_string()),
            ("mode".to_string(), o.mode.clone()),
            ("run_id".to_string(), o.run_id.to_string()),
            ("batteries".to_string(), v.len().to_string()),
        ]),
    )?;
    w.attach(
        "scenario.toml",
        "application/toml",
        o.scenario_text.as_bytes(),
        ipc::monotonic_ns(),
    )?;

    let mut measurements = v
        .ids
        .iter()
        .map(|&id| {
            Channel::open(
                &mut w,
                &format!("bess/measurement/{id}"),
                ns.measurement_subscriber(&node, id)?,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let mut setpoints = Channel::open(&mut w, "bess/setpoint", ns.setpoint_subscriber(&node)?)?;
    let mut edges = v
        .ids
        .iter()
        .enumerate()
        .map(|(i, &id)| {
            Channel::open(
                &mut w,
                &format!("bess/edge/{id}"),
                ns.edge_subscriber(&node, id, v.graph.neighbours(i).len() + 1)?,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let mut events = Channel::open(&mut w, "bess/agent_event", ns.event_subscriber(&node)?)?;
    let mut telemetry = Channel::open(&mut w, "bess/telemetry", ns.telemetry_subscriber(&node)?)?;
    // Woken with the plant (agents notify it after every setpoint).
    let wake = ns.wake_listener(&node, None)?;
    println!("bess-recorder: recording to {}", o.out.display());

    let mut last_flush = ipc::monotonic_ns();
    loop {
        let stop = node.wait(Duration::ZERO).is_err();
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(10));
        for c in measurements.iter_mut() {
            c.drain(&mut w)?;
        }
        setpoints.drain(&mut w)?;
        for c in edges.iter_mut() {
            c.drain(&mut w)?;
        }
        events.drain(&mut w)?;
        telemetry.drain(&mut w)?;
        let now = ipc::monotonic_ns();
        if now - last_flush >= 100_000_000 {
            w.flush(now)?;
            last_flush = now;
        }
        if stop {
            break;
        }
    }

    let mut stats = BTreeMap::new();
    let mut note = |topic: &str, s: &ChannelStats| {
        stats.insert(format!("{topic}.messages"), s.messages.to_string());
        stats.insert(format!("{topic}.lost"), s.lost.to_string());
    };
    for c in &measurements {
        note(&c.topic, &c.stats);
    }
    note(&setpoints.topic, &setpoints.stats);
    for c in &edges {
        note(&c.topic, &c.stats);
    }
    note(&events.topic, &events.stats);
    note(&telemetry.topic, &telemetry.stats);
    w.metadata("recorder_stats", stats)?;
    if let Some(report) = o
        .report_dir
        .as_ref()
        .and_then(|d| std::fs::read_to_string(d.join("report.json")).ok())
    {
        w.metadata(
            "run_result",
            BTreeMap::from([("report_json".to_string(), report)]),
        )?;
    }
    w.finish()?;
    Ok(exit::OK)
}
