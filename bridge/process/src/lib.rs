//! `bess-bridge`: one per host of a run that spans hosts. It carries exactly the
//! samples [`bess_bridge::routes`] names between this host's iceoryx2 services
//! and the other hosts' bridges, over zenoh (peer mode, TCP to the endpoints of
//! the hosts file only, scouting off).
//!
//! The hosts form a star around the plant's host: every other host talks only to
//! it, and it relays what one agent host sends another. Each pair of hosts has one
//! zenoh stream per direction ([`bess_bridge::link_key`]), so samples arrive in
//! the order they were sent. Two sides:
//!
//! - **out** (a thread of ours): waits for the local wake-ups that mean "a sample
//!   for another host is there" (the plant's wakes of remote agents, the agents'
//!   wakes of a remote plant), at most a millisecond, and drains the local
//!   services. The samples that wake a reader on the far side (measurements,
//!   setpoints) are taken first and sent last, so every edge message an agent
//!   sent before its setpoint — and so before the plant's next measurement — is
//!   on the wire before it: in lockstep the far side steps with the same inputs
//!   as on one host.
//! - **in** (zenoh's receiving thread, a callback, with thread-safe iceoryx2
//!   ports): takes the streams to this host in order, relays (on the plant's
//!   host) what another host reads, publishes what this host reads into its
//!   iceoryx2 service with the runtime's own QoS, and then notifies the reader.
//!   No hand-off to another thread: that is a wake-up less per direction.
//!
//! Samples cross as their CDR encoding with the header unchanged (sender,
//! sequence number, tick, stamps), so the recorder's loss accounting sees a gap
//! on any host. A setpoint keeps its agent's pid: the plant tells a restarted
//! process from the one before by it, and never signals a remote one (it is told
//! which agents are remote, and asks their host's launcher over
//! `bess/supervision` instead). The bridge exits half a second
//! after the run's stop went through it, on SIGINT/SIGTERM, or after
//! `idle_exit_s` without a sample.

use anyhow::{anyhow, Context, Result};
use bess_bridge::{
    envelope, frame, frames, host_of_token, host_token, inbox_key, link_key, open_envelope, origin,
    routes, sender_of_key,
};
use bess_bus::{
    exit, AgentEventMsg, Channel, EdgeMsg, HasHeader, Ipc, IpcThreadsafe, MeasurementMsg,
    Namespace, SetpointMsg, SupervisionMsg, TelemetryMsg,
};
use bess_config::{Placement, ValidScenario};
use bess_recorder::Ros2Message;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::CallbackProgression;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

pub struct BridgeOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub placement: &'a Placement,
    /// This host (index into the placement).
    pub host: usize,
    pub run_id: &'a str,
    /// Exit this many seconds after the last sample (a run that ended unseen).
    pub idle_exit_s: f64,
}

/// What the bridge did, for its closing line.
#[derive(Default)]
struct Counts {
    sent: AtomicU64,
    received: AtomicU64,
    relayed: AtomicU64,
    published: AtomicU64,
    refused: AtomicU64,
}

/// Every (origin host, reading host, channel, sender) a placement routes.
type RouteSet = HashSet<(usize, usize, Channel, u32)>;

fn route_set(v: &ValidScenario, p: &Placement) -> RouteSet {
    let mut set = HashSet::new();
    for g in 0..p.hosts.len() {
        for x in 0..p.hosts.len() {
            for r in routes(v, p, g, x) {
                for &s in &r.senders {
                    set.insert((g, x, r.channel, s));
                }
            }
        }
    }
    set
}

/// The zenoh session of host `me`: peer mode, listening on its endpoint only,
/// connected to the plant's host (unless it is that host), no scouting.
fn open_session(p: &Placement, me: usize) -> Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(
        &mut config,
        "listen/endpoints",
        format!("[\"tcp/{}\"]", p.hosts[me].endpoint),
    )?;
    let connect: Vec<String> = (me != p.plant)
        .then(|| format!("\"tcp/{}\"", p.hosts[p.plant].endpoint))
        .into_iter()
        .collect();
    set(
        &mut config,
        "connect/endpoints",
        format!("[{}]", connect.join(",")),
    )?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "scouting/gossip/enabled", "false".into())?;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("opening zenoh on tcp/{}: {e}", p.hosts[me].endpoint))
}

/// A local service the out thread drains.
enum Source {
    Measurement(Subscriber<Ipc, MeasurementMsg, ()>),
    Setpoint(Subscriber<Ipc, SetpointMsg, ()>),
    Edge(Subscriber<Ipc, EdgeMsg, ()>),
    Event(Subscriber<Ipc, AgentEventMsg, ()>),
    Telemetry(Subscriber<Ipc, TelemetryMsg, ()>),
    Supervision(Subscriber<Ipc, SupervisionMsg, ()>),
}

/// One sample taken from a local service, encoded for the wire.
struct Taken {
    channel: Channel,
    sender: u32,
    bytes: Vec<u8>,
    stop: bool,
}

fn take<T: Ros2Message + HasHeader + Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    sub: &Subscriber<Ipc, T, ()>,
    channel: Channel,
    stop: impl Fn(&T) -> bool,
    out: &mut Vec<Taken>,
) -> Result<()> {
    while let Some(s) = sub
        .receive()
        .map_err(|e| anyhow!("{channel}: receive: {e:?}"))?
    {
        let msg = *s.payload();
        drop(s);
        let cdr = bess_recorder::encode(&msg)?;
        out.push(Taken {
            channel,
            sender: msg.header().sender,
            bytes: envelope(channel, &cdr).ok_or_else(|| anyhow!("{channel} is not carried"))?,
            stop: stop(&msg),
        });
    }
    Ok(())
}

impl Source {
    fn open(
        ns: &Namespace,
        node: &iceoryx2::node::Node<Ipc>,
        v: &ValidScenario,
        c: Channel,
    ) -> Result<Source> {
        Ok(match c {
            Channel::Measurement(id) => Source::Measurement(ns.measurement_subscriber(node, id)?),
            Channel::Setpoint => Source::Setpoint(ns.setpoint_subscriber(node)?),
            Channel::Edge(id) => {
                Source::Edge(ns.edge_subscriber(node, id, bess_bus::edge_readers(v, id))?)
            }
            Channel::AgentEvent => Source::Event(ns.event_subscriber(node)?),
            Channel::Telemetry => Source::Telemetry(ns.telemetry_subscriber(node)?),
            Channel::Supervision => Source::Supervision(ns.supervision_subscriber(node)?),
            other => return Err(anyhow!("{other} is not carried between hosts")),
        })
    }

    /// Whether its samples wake a reader on the far side (sent after the rest).
    fn wakes(&self) -> bool {
        matches!(self, Source::Measurement(_) | Source::Setpoint(_))
    }

    fn take(&self, c: Channel, out: &mut Vec<Taken>) -> Result<()> {
        match self {
            Source::Measurement(s) => take(s, c, |m| m.stop == 1, out),
            Source::Setpoint(s) => take(s, c, |_| false, out),
            Source::Edge(s) => take(s, c, |_| false, out),
            Source::Event(s) => take(s, c, |_| false, out),
            Source::Telemetry(s) => take(s, c, |_| false, out),
            Source::Supervision(s) => take(s, c, |_| false, out),
        }
    }
}

/// A local service the in thread publishes into.
/// Its ports are thread-safe: they publish from zenoh's receiving thread.
enum Sink {
    Measurement(Publisher<IpcThreadsafe, MeasurementMsg, ()>),
    Setpoint(Publisher<IpcThreadsafe, SetpointMsg, ()>),
    Edge(Publisher<IpcThreadsafe, EdgeMsg, ()>),
    Event(Publisher<IpcThreadsafe, AgentEventMsg, ()>),
    Telemetry(Publisher<IpcThreadsafe, TelemetryMsg, ()>),
    Supervision(Publisher<IpcThreadsafe, SupervisionMsg, ()>),
}

impl Sink {
    fn open(
        ns: &Namespace,
        node: &iceoryx2::node::Node<IpcThreadsafe>,
        v: &ValidScenario,
        c: Channel,
    ) -> Result<Sink> {
        Ok(match c {
            Channel::Measurement(id) => Sink::Measurement(ns.measurement_publisher(node, id)?),
            Channel::Setpoint => Sink::Setpoint(ns.setpoint_publisher(node)?),
            Channel::Edge(id) => {
                Sink::Edge(ns.edge_publisher(node, id, bess_bus::edge_readers(v, id))?)
            }
            Channel::AgentEvent => Sink::Event(ns.event_publisher(node)?),
            Channel::Telemetry => Sink::Telemetry(ns.telemetry_publisher(node)?),
            Channel::Supervision => Sink::Supervision(ns.supervision_publisher(node)?),
            other => return Err(anyhow!("{other} is not carried between hosts")),
        })
    }

    /// Decodes and publishes one sample; returns its sender and whether it is the
    /// run's stop.
    fn publish(&self, c: Channel, cdr: &[u8]) -> Result<(u32, bool)> {
        let topic = c.topic();
        let decode = |what| anyhow!("{topic}: {what}");
        Ok(match self {
            Sink::Measurement(p) => {
                let m: MeasurementMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, m).map_err(|e| decode(format!("{e:#}")))?;
                (m.header.sender, m.stop == 1)
            }
            Sink::Setpoint(p) => {
                let s: SetpointMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, s).map_err(|e| decode(format!("{e:#}")))?;
                (s.header.sender, false)
            }
            Sink::Edge(p) => {
                let e: EdgeMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, e).map_err(|e| decode(format!("{e:#}")))?;
                (e.header.sender, false)
            }
            Sink::Event(p) => {
                let e: AgentEventMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, e).map_err(|e| decode(format!("{e:#}")))?;
                (e.header.sender, false)
            }
            Sink::Telemetry(p) => {
                let t: TelemetryMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, t).map_err(|e| decode(format!("{e:#}")))?;
                (t.header.sender, false)
            }
            Sink::Supervision(p) => {
                let s: SupervisionMsg = bess_bus::schema::decode(cdr, &topic)?;
                bess_bus::send(p, s).map_err(|e| decode(format!("{e:#}")))?;
                (s.header.sender, false)
            }
        })
    }
}

/// The header sender of an envelope's sample, without publishing it.
fn sender_of(c: Channel, cdr: &[u8]) -> Result<u32> {
    let topic = c.topic();
    // Every layout starts with the header: decode just it.
    let h: bess_bus::Header = bess_bus::schema::decode(cdr, &topic)?;
    Ok(h.sender)
}

/// When the bridge should go: the run's stop went through it (then half a
/// second more for the last samples), a signal, or too long without a sample.
struct Ending {
    quit: AtomicBool,
    stop_at: std::sync::Mutex<Option<Instant>>,
    last_sample: std::sync::Mutex<Instant>,
    idle: Duration,
}

impl Ending {
    fn saw_stop(&self) {
        if let Ok(mut s) = self.stop_at.lock() {
            s.get_or_insert_with(Instant::now);
        }
    }
    fn saw_sample(&self) {
        if let Ok(mut t) = self.last_sample.lock() {
            *t = Instant::now();
        }
    }
    fn stopped(&self) -> bool {
        self.stop_at.lock().ok().is_some_and(|s| s.is_some())
    }
    fn done(&self) -> bool {
        let stopped = self
            .stop_at
            .lock()
            .ok()
            .and_then(|s| *s)
            .is_some_and(|t| t.elapsed() > Duration::from_millis(500));
        let idle = self
            .last_sample
            .lock()
            .is_ok_and(|t| t.elapsed() > self.idle);
        self.quit.load(Ordering::Relaxed) || stopped || idle
    }
}

/// The receiving side: what zenoh's callback publishes into this host's
/// services (and, on the plant's host, relays to the other hosts).
struct Inward {
    placement: Placement,
    me: usize,
    set: RouteSet,
    sinks: HashMap<Channel, Sink>,
    /// The wake-ups given here to the local reader of a remote sample.
    notifiers: HashMap<Option<u32>, Notifier<IpcThreadsafe>>,
    links: Arc<BTreeMap<usize, zenoh::pubsub::Publisher<'static>>>,
    counts: Arc<Counts>,
    ending: Arc<Ending>,
    /// Of the notices this bridge publishes (a lost host).
    seq: u64,
    gone: HashSet<usize>,
    /// The first error of a callback (the run then ends with it).
    failed: Option<anyhow::Error>,
}

impl Inward {
    /// One batch from the host whose stream `key` is: relays first (on the plant's
    /// host) what other hosts read, then publishes what this host reads, each
    /// sample before its reader's wake-up.
    fn batch(&mut self, key: &str, batch: &[u8]) -> Result<()> {
        let (p, me) = (&self.placement, self.me);
        self.ending.saw_sample();
        let known = sender_of_key(key).and_then(|n| p.index_of(n)).is_some();
        if !known {
            self.counts.refused.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        // What goes on to other hosts, per host, in the order it came.
        let mut relay: BTreeMap<usize, Vec<u8>> = BTreeMap::new();
        // What this host reads, published once the relays are on the wire.
        let mut local: Vec<(Channel, &[u8])> = Vec::new();
        for one in frames(batch) {
            self.counts.received.fetch_add(1, Ordering::Relaxed);
            let parsed = one.ok().and_then(|one| {
                let (c, cdr) = open_envelope(one).ok()?;
                let sender = sender_of(c, cdr).ok()?;
                Some((one, c, cdr, origin(p, sender)?, sender))
            });
            let Some((one, c, cdr, g, sender)) = parsed else {
                self.counts.refused.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            if me == p.plant {
                for &x in self.links.keys() {
                    if x != g && self.set.contains(&(g, x, c, sender)) {
                        frame(relay.entry(x).or_default(), one);
                        self.counts.relayed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            if self.set.contains(&(g, me, c, sender)) {
                local.push((c, cdr));
            }
        }
        // What goes on first: a sample published here can wake the plant, whose
        // next measurement must not overtake what this batch relays.
        for (x, batch) in relay {
            if let Some(link) = self.links.get(&x) {
                link.put(batch)
                    .wait()
                    .map_err(|e| anyhow!("relaying to {}: {e}", p.hosts[x].name))?;
            }
        }
        for (c, cdr) in local {
            let Some(sink) = self.sinks.get(&c) else {
                self.counts.refused.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            let (_, stop) = sink.publish(c, cdr)?;
            self.counts.published.fetch_add(1, Ordering::Relaxed);
            // Published first, then the reader is woken.
            let wake = match c {
                Channel::Measurement(id) => self.notifiers.get(&Some(id)),
                Channel::Setpoint => self.notifiers.get(&None),
                _ => None,
            };
            if let Some(n) = wake {
                let _ = n.notify();
            }
            if stop {
                self.ending.saw_stop();
            }
        }
        Ok(())
    }

    /// Host `name`'s token is there (again): should it go, that is a new loss.
    fn host_back(&mut self, name: &str) {
        if let Some(x) = self.placement.index_of(name) {
            if self.gone.remove(&x) {
                eprintln!("bess-bridge: host {name} is back; its agents rejoin as they announce themselves");
            }
        }
    }

    /// Host `name` went before the run's stop: each of its agents is told to the
    /// plant as crashed, on the port the other launchers' notices come by.
    fn host_lost(&mut self, name: &str) -> Result<()> {
        let p = &self.placement;
        let Some(x) = p.index_of(name).filter(|&x| self.gone.insert(x)) else {
            return Ok(());
        };
        let Some(Sink::Supervision(notices)) = self.sinks.get(&Channel::Supervision) else {
            return Ok(());
        };
        eprintln!(
            "bess-bridge: host {} is gone; its agents {:?} count as crashed",
            p.hosts[x].name, p.hosts[x].agents
        );
        for &battery in &p.hosts[x].agents {
            self.seq += 1;
            bess_bus::send(
                notices,
                SupervisionMsg {
                    header: bess_bus::Header {
                        sender: bess_bus::BRIDGE_ID,
                        seq: self.seq,
                        send_stamp_ns: bess_bus::monotonic_ns(),
                        ..Default::default()
                    },
                    battery,
                    kind: bess_bus::SupervisionKind::Crashed as u8,
                    exit_code: bess_bus::HOST_LOST,
                    ..Default::default()
                },
            )?;
        }
        Ok(())
    }
}

/// Runs the bridge of host `o.host` until the run's end; returns the exit code.
pub fn run(o: BridgeOptions) -> Result<u8> {
    let (v, p, me) = (o.scenario, o.placement, o.host);
    let name = p
        .hosts
        .get(me)
        .map(|h| h.name.clone())
        .ok_or_else(|| anyhow!("no host {me} in the placement"))?;
    let ns = Namespace::of_run(o.run_id, v)?;
    let set = route_set(v, p);
    let peers: Vec<usize> = if me == p.plant {
        (0..p.hosts.len()).filter(|&x| x != me).collect()
    } else {
        vec![p.plant]
    };
    let session = open_session(p, me)?;
    let mut links = BTreeMap::new();
    for &x in &peers {
        let key = link_key(o.run_id, &name, &p.hosts[x].name);
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| anyhow!("zenoh publisher {key}: {e}"))?;
        links.insert(x, publisher);
    }
    // Every other host holds a token while it runs; the plant's host watches them:
    // a host that goes before the run's stop is the crash of its agents.
    let _token = if me != p.plant {
        Some(
            session
                .liveliness()
                .declare_token(host_token(o.run_id, &name))
                .wait()
                .map_err(|e| anyhow!("zenoh liveliness token: {e}"))?,
        )
    } else {
        None
    };
    let host_watch = if me == p.plant {
        Some(
            session
                .liveliness()
                .declare_subscriber(host_token(o.run_id, "*"))
                .with(zenoh::handlers::FifoChannel::new(256))
                .wait()
                .map_err(|e| anyhow!("zenoh liveliness subscriber: {e}"))?,
        )
    } else {
        None
    };
    // Where each local sender's samples go: the plant's host sends to every
    // reading host; another host sends everything to the plant's host.
    let mut destinations: BTreeMap<(Channel, u32), Vec<usize>> = BTreeMap::new();
    for &(g, x, c, s) in &set {
        if g == me {
            let to = if me == p.plant { x } else { p.plant };
            let d = destinations.entry((c, s)).or_default();
            if !d.contains(&to) {
                d.push(to);
            }
        }
    }
    let out_channels: Vec<Channel> = {
        let mut c: Vec<Channel> = destinations.keys().map(|(c, _)| *c).collect();
        c.dedup();
        c
    };
    let in_channels: Vec<Channel> = {
        let mut c: Vec<Channel> = set
            .iter()
            .filter(|&&(g, x, _, _)| x == me && g != me)
            .map(|&(_, _, c, _)| c)
            .collect();
        c.sort();
        c.dedup();
        c
    };
    // The wake-ups: listened to here when the far side's reader needs one; given
    // here to the local reader of a remote sample.
    let remote_ids: Vec<u32> = v
        .ids
        .iter()
        .copied()
        .filter(|&id| p.host_of(id) != Some(me))
        .collect();
    let local_ids: Vec<u32> = v
        .ids
        .iter()
        .copied()
        .filter(|&id| p.host_of(id) == Some(me))
        .collect();
    let listen_to: Vec<Option<u32>> = if me == p.plant {
        remote_ids.iter().map(|&id| Some(id)).collect()
    } else {
        vec![None]
    };

    let ending = Arc::new(Ending {
        quit: AtomicBool::new(false),
        stop_at: Default::default(),
        last_sample: std::sync::Mutex::new(Instant::now()),
        idle: Duration::from_secs_f64(o.idle_exit_s.max(1.0)),
    });
    let counts = Arc::new(Counts::default());
    let links = Arc::new(links);

    // The receiving side runs in zenoh's own receiving thread (a callback), as
    // zenoh's ping-pong does: a sample is published and its reader woken without
    // a hand-off to another thread of ours.
    let in_node = ns.node_of::<IpcThreadsafe>(&format!("bess_bridge_in_{}", std::process::id()))?;
    let sinks: HashMap<Channel, Sink> = in_channels
        .iter()
        .map(|&c| Ok((c, Sink::open(&ns, &in_node, v, c)?)))
        .collect::<Result<_>>()?;
    let mut notifiers: HashMap<Option<u32>, Notifier<IpcThreadsafe>> = HashMap::new();
    if me == p.plant {
        notifiers.insert(None, ns.wake_notifier(&in_node, None)?);
    } else {
        for &id in &local_ids {
            notifiers.insert(Some(id), ns.wake_notifier(&in_node, Some(id))?);
        }
    }
    let inward = Arc::new(Mutex::new(Inward {
        placement: p.clone(),
        me,
        set: set.clone(),
        sinks,
        notifiers,
        links: Arc::clone(&links),
        counts: Arc::clone(&counts),
        ending: Arc::clone(&ending),
        seq: 0,
        gone: HashSet::new(),
        failed: None,
    }));
    let inbox = {
        let inward = Arc::clone(&inward);
        let ending = Arc::clone(&ending);
        session
            .declare_subscriber(inbox_key(o.run_id, &name))
            .callback(move |sample| {
                let mut i = inward.lock().unwrap_or_else(|e| e.into_inner());
                let key = sample.key_expr().as_str().to_string();
                if let Err(e) = i.batch(&key, &sample.payload().to_bytes()) {
                    i.failed.get_or_insert(e);
                    ending.quit.store(true, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow!("zenoh subscriber: {e}"))?
    };

    let result = std::thread::scope(|scope| -> Result<()> {
        // A host whose token went before the run's stop: its agents crashed, as
        // far as the plant can know (told as the launcher tells a crash).
        let watching = scope.spawn(|| -> Result<()> {
            while !ending.done() {
                let Some(watch) = &host_watch else {
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                };
                if let Ok(Some(s)) = watch.recv_timeout(Duration::from_millis(50)) {
                    let Some(n) = host_of_token(s.key_expr().as_str()) else {
                        continue;
                    };
                    let mut i = inward.lock().unwrap_or_else(|e| e.into_inner());
                    match s.kind() {
                        zenoh::sample::SampleKind::Delete if !ending.stopped() => i.host_lost(n)?,
                        // A host started again (`bess-hil host` after a loss): its
                        // agents rejoin as newcomers, and a later loss is told again.
                        zenoh::sample::SampleKind::Put => i.host_back(n),
                        _ => {}
                    }
                }
            }
            Ok(())
        });

        let outgoing = (|| -> Result<()> {
            let node = ns.node(&format!("bess_bridge_out_{}", std::process::id()))?;
            let sources: Vec<(Channel, Source)> = out_channels
                .iter()
                .map(|&c| Ok((c, Source::open(&ns, &node, v, c)?)))
                .collect::<Result<_>>()?;
            let listeners: Vec<Listener<Ipc>> = listen_to
                .iter()
                .map(|&t| ns.wake_listener(&node, t))
                .collect::<Result<_>>()?;
            let waitset = iceoryx2::prelude::WaitSetBuilder::new()
                .create::<Ipc>()
                .map_err(|e| anyhow!("creating a wait set: {e:?}"))?;
            let _guards = listeners
                .iter()
                .map(|l| waitset.attach_notification(l))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| anyhow!("waiting on the wakes: {e:?}"))?;
            println!(
                "bess-bridge: host {name} ready on tcp/{} ({} peer(s))",
                p.hosts[me].endpoint,
                peers.len()
            );
            let mut first: Vec<Taken> = Vec::new();
            let mut rest: Vec<Taken> = Vec::new();
            while !ending.done() {
                if node.wait(Duration::ZERO).is_err() {
                    ending.quit.store(true, Ordering::Relaxed);
                    break;
                }
                // Any of the wakes (the plant wakes each remote agent in turn), at
                // most a millisecond; the notifications are consumed.
                let _ = waitset.wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Continue,
                    Duration::from_millis(1),
                );
                for l in &listeners {
                    let _ = l.try_wait(|_| {});
                }
                // The samples that wake a reader are taken first and sent last.
                for (c, s) in sources.iter().filter(|(_, s)| s.wakes()) {
                    s.take(*c, &mut first)?;
                }
                for (c, s) in sources.iter().filter(|(_, s)| !s.wakes()) {
                    s.take(*c, &mut rest)?;
                }
                // One put per host and pass, the samples in the order above.
                let mut batches: BTreeMap<usize, Vec<u8>> = BTreeMap::new();
                for t in rest.drain(..).chain(first.drain(..)) {
                    ending.saw_sample();
                    for &to in destinations
                        .get(&(t.channel, t.sender))
                        .into_iter()
                        .flatten()
                    {
                        frame(batches.entry(to).or_default(), &t.bytes);
                        counts.sent.fetch_add(1, Ordering::Relaxed);
                    }
                    if t.stop {
                        ending.saw_stop();
                    }
                }
                for (to, batch) in batches {
                    if let Some(link) = links.get(&to) {
                        link.put(batch)
                            .wait()
                            .map_err(|e| anyhow!("sending to {}: {e}", p.hosts[to].name))?;
                    }
                }
            }
            Ok(())
        })();
        ending.quit.store(true, Ordering::Relaxed);
        let watching = watching
            .join()
            .map_err(|_| anyhow!("the bridge's host watch panicked"))?;
        outgoing.and(watching)
    });
    // No callback runs once the subscriber is gone.
    let _ = inbox.undeclare().wait();
    let failed = inward
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .failed
        .take();
    let result = result.and(failed.map_or(Ok(()), Err));
    let c = |a: &AtomicU64| a.load(Ordering::Relaxed);
    println!(
        "bess-bridge: host {name}: sent {}, received {}, relayed {}, published {}, refused {}",
        c(&counts.sent),
        c(&counts.received),
        c(&counts.relayed),
        c(&counts.published),
        c(&counts.refused)
    );
    drop(inward);
    drop(links);
    let _ = session.close().wait();
    result.context("bridging")?;
    Ok(exit::OK)
}

/// Which host of `p` is `name`, or why not.
pub fn host_index(p: &Placement, name: &str) -> Result<usize> {
    p.index_of(name).ok_or_else(|| {
        let names: Vec<&str> = p.hosts.iter().map(|h| h.name.as_str()).collect();
        bess_bus::fail(
            exit::ERROR,
            format!("no host {name:?} in the hosts file (its hosts: {names:?})"),
        )
    })
}

/// The benchmark ping-pongs' closing line: how many round trips, their mean and
/// percentiles (µs), as JSON. `rtt_us` is sorted in place; at least one.
pub fn round_trips_json(rtt_us: &mut [f64]) -> String {
    rtt_us.sort_by(f64::total_cmp);
    let at = |q: f64| rtt_us[((rtt_us.len() - 1) as f64 * q) as usize];
    let mean = rtt_us.iter().sum::<f64>() / rtt_us.len().max(1) as f64;
    format!(
        "{{\"rounds\": {}, \"mean_us\": {mean:.1}, \"p50_us\": {:.1}, \"p99_us\": {:.1}, \"max_us\": {:.1}}}",
        rtt_us.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    )
}
