//! `replay play`: republishes a recorded run onto iceoryx2, into a namespace of its
//! own, with the original relative timing (receive times of the log), scaled by
//! `speed`, or as fast as possible — so a live agent, a second recorder or any
//! iceoryx2 tool can consume a recorded run. Measurements also ring their agent's
//! wake-up and setpoints the plant's, as the live processes do. `exclude` leaves
//! out everything an agent sent, so a live agent of that id can take its place.

use crate::replay::{decode, scenario_of};
use anyhow::Result;
use bess_bus::{self as ipc, Channel, Ipc, Message, Namespace, Role, Row, Visit};
use bess_recorder::Log;
use iceoryx2::node::Node;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use std::collections::HashMap;
use std::time::{Duration, Instant};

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

/// One played channel: its publisher and the wake-up its reader waits on.
struct Played<T: Message> {
    publisher: Publisher<Ipc, T, ()>,
    wake: Option<Notifier<Ipc>>,
    /// An agent's channel: an excluded agent's samples are left out.
    by_agents: bool,
    /// Only observers read it (agent events, telemetry): a failed send skips the
    /// sample instead of ending the play.
    for_observers: bool,
}

/// A played channel whatever its payload.
trait Play {
    /// Publishes one logged message unless its sender is excluded; whether it did.
    fn play(&self, data: &[u8], topic: &str, excluded: &dyn Fn(u32) -> bool) -> Result<bool>;
}

impl<T: Message> Play for Played<T> {
    fn play(&self, data: &[u8], topic: &str, excluded: &dyn Fn(u32) -> bool) -> Result<bool> {
        let msg: T = decode(data, topic)?;
        if self.by_agents && excluded(msg.header().sender) {
            return Ok(false);
        }
        let sent = ipc::send(&self.publisher, msg);
        if self.for_observers && sent.is_err() {
            return Ok(false);
        }
        sent?;
        if let Some(wake) = &self.wake {
            let _ = wake.notify();
        }
        Ok(true)
    }
}

/// A publisher for every recorded row of the channel table, but supervision (the
/// launcher's and the plant's conversation of that run) and an excluded agent's
/// own channels (a live agent of that id publishes them).
struct OpenPlayed<'a> {
    ns: &'a Namespace,
    node: &'a Node<Ipc>,
    exclude: &'a [u32],
    out: HashMap<Channel, Box<dyn Play>>,
}

impl Visit for OpenPlayed<'_> {
    type Error = anyhow::Error;
    fn row<T: Message>(&mut self, row: Row) -> Result<()> {
        let excluded = matches!(row.from, Role::Agent(id) if self.exclude.contains(&id));
        if !row.recorded || row.from == Role::Supervisors || excluded {
            return Ok(());
        }
        let wake = row
            .wakes
            .map(|w| self.ns.wake_notifier(self.node, w))
            .transpose()?;
        let publisher = self.ns.row_publisher::<T, _>(self.node, &row)?;
        let played = Played {
            publisher,
            wake,
            by_agents: matches!(row.from, Role::Agent(_) | Role::Agents),
            for_observers: row.to == Role::Observers && row.from == Role::Agents,
        };
        self.out.insert(row.channel, Box::new(played));
        Ok(())
    }
}

/// Publishes the log; returns what it did.
pub fn play(log: &Log, o: &PlayOptions) -> Result<PlayStats> {
    let v = scenario_of(log)?;
    let ns = Namespace::of_run(o.run_id, &v)?;
    let node = ns.node("bess_play")?;
    let mut open = OpenPlayed {
        ns: &ns,
        node: &node,
        exclude: o.exclude,
        out: HashMap::new(),
    };
    ns.rows(&mut open)?;
    let played = open.out;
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
        let sent = match Channel::parse(&m.topic).and_then(|c| played.get(&c)) {
            Some(p) => p.play(&m.data, &m.topic, &excluded)?,
            None => false,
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
