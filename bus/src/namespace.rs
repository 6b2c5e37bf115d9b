//! The iceoryx2 layer shared by every process of a run: the run's namespace and
//! its services, opened with one set of QoS (whoever creates a
//! service fixes its QoS, so every process must open it identically).
//!
//! The channels and their QoS are listed in the crate doc.

use crate::channel::{Channel, Wake};
use crate::*;
use anyhow::{anyhow, Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service as Flavour;

/// The iceoryx2 service flavour of every bess-hil port (inter-process).
pub type Ipc = iceoryx2::service::ipc::Service;
/// The same services with thread-safe ports (a port may move between threads);
/// it opens the very services [`Ipc`] opens.
pub type IpcThreadsafe = iceoryx2::service::ipc_threadsafe::Service;

/// Extra subscribers every service allows beyond its own readers: the recorder, a
/// live observer, and one more (tools, or a live observer started while a killed
/// one's port is not yet cleaned up).
const OBSERVERS: usize = 3;
/// The longest host stall a reader must ride out without losing a sample (this VM
/// stalls processes for up to 100–250 ms now and then).
pub const STALL_S: f64 = 0.25;

/// Subscriber buffer of one publisher → subscriber connection (iceoryx2 keeps one
/// queue per pair), in samples: what one publisher sends at `per_tick` samples a
/// tick during [`STALL_S`], twice over, and never under 1024.
pub fn stall_buffer(tick_rate_hz: f64, per_tick: usize) -> usize {
    let during_stall = (tick_rate_hz * STALL_S * per_tick as f64).ceil() as usize;
    (2 * during_stall).max(1024)
}

/// One publish-subscribe service: its name, the publishers and (own) subscribers it
/// admits, and how many samples one publisher sends per tick at most.
struct Service {
    name: String,
    publishers: usize,
    subscribers: usize,
    per_tick: usize,
}

impl Service {
    fn new(channel: Channel, publishers: usize, subscribers: usize, per_tick: usize) -> Service {
        Service {
            name: channel.topic(),
            publishers,
            subscribers,
            per_tick,
        }
    }
}

/// The QoS of one service as every process of a run opens it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Qos {
    pub service: String,
    pub kind: &'static str,
    /// Publishers (pub/sub) or notifiers (event) admitted.
    pub publishers: usize,
    /// Subscribers (pub/sub) or listeners (event) admitted, observers included.
    pub subscribers: usize,
    pub max_nodes: usize,
    /// Subscriber buffer per publisher (pub/sub), samples.
    pub buffer: usize,
}

/// A run's iceoryx2 namespace and sizing.
#[derive(Debug, Clone)]
pub struct Namespace {
    pub run_id: String,
    /// Number of batteries (sizes publishers, subscribers and nodes).
    pub batteries: usize,
    /// Plant rate (sizes subscriber buffers).
    pub tick_rate_hz: f64,
    config: Config,
}

/// A run id made of what `[A-Za-z0-9]` allows: iceoryx2 file names are short and plain.
pub fn sanitize_run_id(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(24)
        .collect()
}

impl Namespace {
    pub fn new(run_id: &str, batteries: usize, tick_rate_hz: f64) -> Result<Namespace> {
        let run_id = sanitize_run_id(run_id);
        if run_id.is_empty() {
            return Err(anyhow!("the run id must contain letters or digits"));
        }
        let mut config = Config::default();
        let prefix = format!("{PREFIX}{run_id}_");
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| anyhow!("run id {run_id:?} makes an invalid iceoryx2 prefix: {e:?}"))?;
        // The default buffer of expired connections costs ≈ 470 kB heap per subscriber.
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = 4;
        Ok(Namespace {
            run_id,
            batteries,
            tick_rate_hz,
            config,
        })
    }

    /// Whether a live node (of any process) is in this namespace.
    pub fn has_live_nodes(&self) -> bool {
        let mut alive = false;
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if matches!(state, NodeState::Alive(_)) {
                alive = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        alive
    }

    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>> {
        self.node_of::<ipc::Service>(name)
    }

    /// A node of another service flavour: the bridge's receiving side publishes
    /// from zenoh's callback thread, so its ports must be thread-safe
    /// ([`IpcThreadsafe`]); the shared-memory layout is the same as [`Ipc`]'s.
    pub fn node_of<S: Flavour>(&self, name: &str) -> Result<Node<S>> {
        let node_name = NodeName::new(name).map_err(|e| anyhow!("node name {name:?}: {e:?}"))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<S>()
            .map_err(|e| anyhow!("creating iceoryx2 node {name}: {e:?}"))
    }

    /// Plant, recorder, launcher, every agent, observers, and one agent being
    /// replaced while its predecessor's node is not yet cleaned up.
    fn max_nodes(&self) -> usize {
        self.batteries + 4 + OBSERVERS
    }

    /// The QoS every process opens the services an agent touches with, for a run
    /// of `v` (the agent contract's table; all have history 0 and safe overflow).
    pub fn agent_qos(&self, v: &bess_config::ValidScenario, id: u32) -> Vec<Qos> {
        let pubsub = |s: Service| Qos {
            service: s.name,
            kind: "publish-subscribe",
            publishers: s.publishers,
            subscribers: s.subscribers + OBSERVERS,
            max_nodes: self.max_nodes(),
            buffer: stall_buffer(self.tick_rate_hz, s.per_tick),
        };
        let event = |name: String, notifiers: usize| Qos {
            service: name,
            kind: "event",
            publishers: notifiers + OBSERVERS,
            subscribers: 1 + OBSERVERS,
            max_nodes: self.max_nodes(),
            buffer: 0,
        };
        let mut out = vec![
            pubsub(self.measurement(id)),
            event(wake_name(Some(id), self.batteries).0, 1),
            pubsub(self.setpoint()),
            event(wake_name(None, self.batteries).0, self.batteries),
            pubsub(self.edge(id, crate::edge_readers(v, id))),
        ];
        let peers = v
            .index_of(id)
            .map(|i| v.graph.neighbours(i).to_vec())
            .unwrap_or_default();
        for j in peers {
            let p = v.ids[j];
            out.push(pubsub(self.edge(p, crate::edge_readers(v, p))));
        }
        out.push(pubsub(self.agent_event()));
        out.push(pubsub(self.telemetry()));
        out
    }

    fn pubsub<S: Flavour, T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<S>,
        name: &str,
        publishers: usize,
        subscribers: usize,
        per_tick: usize,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>> {
        let service: ServiceName = name
            .try_into()
            .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(publishers)
            .max_subscribers(subscribers + OBSERVERS)
            .max_nodes(self.max_nodes())
            .subscriber_max_buffer_size(stall_buffer(self.tick_rate_hz, per_tick))
            .history_size(0)
            // Overwrite the oldest on overflow: a stalled or killed reader never
            // blocks a writer (RetryUntilDelivered without overflow would).
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow!("opening service {name}: {e:?}"))
    }

    fn event<S: Flavour>(
        &self,
        node: &Node<S>,
        name: &str,
        notifiers: usize,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
        let service: ServiceName = name
            .try_into()
            .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
        node.service_builder(&service)
            .event()
            .max_notifiers(notifiers + OBSERVERS)
            .max_listeners(1 + OBSERVERS)
            .max_nodes(self.max_nodes())
            .open_or_create()
            .map_err(|e| anyhow!("opening event service {name}: {e:?}"))
    }

    fn publisher<S: Flavour, T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<S>,
        s: Service,
    ) -> Result<Publisher<S, T, ()>> {
        self.pubsub::<S, T>(node, &s.name, s.publishers, s.subscribers, s.per_tick)?
            .publisher_builder()
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", s.name))
    }

    fn subscriber<S: Flavour, T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<S>,
        s: Service,
    ) -> Result<Subscriber<S, T, ()>> {
        self.pubsub::<S, T>(node, &s.name, s.publishers, s.subscribers, s.per_tick)?
            .subscriber_builder()
            .buffer_size(stall_buffer(self.tick_rate_hz, s.per_tick))
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", s.name))
    }

    /// Plant → agent `id`, one per tick.
    fn measurement(&self, id: u32) -> Service {
        Service::new(Channel::Measurement(id), 1, 1, 1)
    }
    /// Every agent → plant, one per agent and tick.
    fn setpoint(&self) -> Service {
        Service::new(Channel::Setpoint, self.batteries, 1, 1)
    }
    /// Agent `id` → its neighbours (`readers`: [`crate::edge_readers`]);
    /// at most a request and a reply per estimator and edge per tick.
    fn edge(&self, id: u32, readers: usize) -> Service {
        Service::new(Channel::Edge(id), 1, readers, 4 * readers.max(1))
    }
    fn agent_event(&self) -> Service {
        Service::new(Channel::AgentEvent, self.batteries, 1, 4)
    }
    fn telemetry(&self) -> Service {
        Service::new(Channel::Telemetry, self.batteries, 0, 4)
    }
    fn plant_tick(&self) -> Service {
        Service::new(Channel::PlantTick, 1, 0, 1)
    }
    fn recorder_status(&self) -> Service {
        Service::new(Channel::RecorderStatus, 1, 0, 1)
    }
    /// At most one a drain pass, which takes at least one plant tick.
    fn recorder_progress(&self) -> Service {
        Service::new(Channel::RecorderProgress, 1, 1, 1)
    }
    pub fn recorder_progress_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, RecorderProgressMsg, ()>> {
        self.publisher(node, self.recorder_progress())
    }
    pub fn recorder_progress_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, RecorderProgressMsg, ()>> {
        self.subscriber(node, self.recorder_progress())
    }
    /// The launcher, the plant and a bridge (the other hosts' launchers' notices,
    /// a host that went away) publish; the plant, the launcher and a bridge (the
    /// plant's requests to other hosts) read, and observers. Rare.
    fn supervision(&self) -> Service {
        Service::new(Channel::Supervision, 3, 3, 4)
    }
    pub fn supervision_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, SupervisionMsg, ()>> {
        self.publisher(node, self.supervision())
    }
    pub fn supervision_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, SupervisionMsg, ()>> {
        self.subscriber(node, self.supervision())
    }

    pub fn measurement_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
        id: u32,
    ) -> Result<Publisher<S, MeasurementMsg, ()>> {
        self.publisher(node, self.measurement(id))
    }
    pub fn measurement_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
        id: u32,
    ) -> Result<Subscriber<S, MeasurementMsg, ()>> {
        self.subscriber(node, self.measurement(id))
    }
    pub fn setpoint_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, SetpointMsg, ()>> {
        self.publisher(node, self.setpoint())
    }
    pub fn setpoint_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, SetpointMsg, ()>> {
        self.subscriber(node, self.setpoint())
    }
    /// `readers`: [`crate::edge_readers`] of the sender.
    pub fn edge_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
        id: u32,
        readers: usize,
    ) -> Result<Publisher<S, EdgeMsg, ()>> {
        self.publisher(node, self.edge(id, readers))
    }
    pub fn edge_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
        id: u32,
        readers: usize,
    ) -> Result<Subscriber<S, EdgeMsg, ()>> {
        self.subscriber(node, self.edge(id, readers))
    }
    pub fn event_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, AgentEventMsg, ()>> {
        self.publisher(node, self.agent_event())
    }
    pub fn event_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, AgentEventMsg, ()>> {
        self.subscriber(node, self.agent_event())
    }
    pub fn telemetry_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, TelemetryMsg, ()>> {
        self.publisher(node, self.telemetry())
    }
    pub fn telemetry_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, TelemetryMsg, ()>> {
        self.subscriber(node, self.telemetry())
    }
    pub fn plant_tick_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, PlantTickMsg, ()>> {
        self.publisher(node, self.plant_tick())
    }
    pub fn plant_tick_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, PlantTickMsg, ()>> {
        self.subscriber(node, self.plant_tick())
    }
    pub fn recorder_status_publisher<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Publisher<S, RecorderStatusMsg, ()>> {
        self.publisher(node, self.recorder_status())
    }
    pub fn recorder_status_subscriber<S: Flavour>(
        &self,
        node: &Node<S>,
    ) -> Result<Subscriber<S, RecorderStatusMsg, ()>> {
        self.subscriber(node, self.recorder_status())
    }
    /// `target`: a battery id, or `None` for the plant's wake-up.
    pub fn wake_notifier<S: Flavour>(
        &self,
        node: &Node<S>,
        target: Option<u32>,
    ) -> Result<Notifier<S>> {
        let (name, notifiers) = wake_name(target, self.batteries);
        self.event(node, &name, notifiers)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("{name}: {e:?}"))
    }
    pub fn wake_listener<S: Flavour>(
        &self,
        node: &Node<S>,
        target: Option<u32>,
    ) -> Result<Listener<S>> {
        let (name, notifiers) = wake_name(target, self.batteries);
        self.event(node, &name, notifiers)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("{name}: {e:?}"))
    }
}

fn wake_name(target: Option<u32>, batteries: usize) -> (String, usize) {
    match target {
        Some(id) => (Wake::Agent(id).topic(), 1),
        None => (Wake::Plant.topic(), batteries),
    }
}

/// Where iceoryx2 keeps its files besides `/dev/shm`.
pub const ICEORYX2_ROOT: &str = "/tmp/iceoryx2";

/// The start of every file name of a run's namespace: `bess_<run id>_`.
pub const PREFIX: &str = "bess_";

/// The file whose lock says who owns run `run_id` ([`crate::owner`]): among the
/// run's namespace files, with their prefix, but removed only by its owner (the
/// lock goes with it), never by [`remove_namespace_files`].
pub fn owner_file(run_id: &str) -> std::path::PathBuf {
    std::path::Path::new(ICEORYX2_ROOT).join(format!("{PREFIX}{}_owner", sanitize_run_id(run_id)))
}

/// Takes the owner lock of run `run_id` for this process (`what`: `bess-hil run`,
/// `bess-hil host b`), creating `/tmp/iceoryx2` if needed.
pub fn own_run_id(
    run_id: &str,
    what: &str,
    scenario: &str,
    out: Option<&std::path::Path>,
) -> std::result::Result<crate::owner::OwnerLock, crate::owner::LockError> {
    std::fs::create_dir_all(ICEORYX2_ROOT).map_err(|source| crate::owner::LockError::Io {
        path: ICEORYX2_ROOT.into(),
        source,
    })?;
    let me = crate::owner::Holder::me(what, &sanitize_run_id(run_id), scenario, out);
    crate::owner::OwnerLock::take(&owner_file(run_id), &me)
}

/// The card that names the scenario file a running run's processes read: how
/// `bess-hil live --run-id ID` finds the run's batteries and graph. It is written
/// among the run's namespace files, with their prefix, so it goes with them
/// ([`remove_namespace_files`]) and is seen only where the run's iceoryx2 files are.
pub fn scenario_card(run_id: &str) -> std::path::PathBuf {
    std::path::Path::new(ICEORYX2_ROOT)
        .join(format!("{PREFIX}{}_scenario_card", sanitize_run_id(run_id)))
}

/// Writes run `run_id`'s [`scenario_card`]: the absolute path of `scenario`.
pub fn write_scenario_card(run_id: &str, scenario: &std::path::Path) -> Result<()> {
    let absolute = std::path::absolute(scenario)
        .with_context(|| format!("the path of {}", scenario.display()))?;
    let card = scenario_card(run_id);
    std::fs::create_dir_all(ICEORYX2_ROOT).with_context(|| format!("creating {ICEORYX2_ROOT}"))?;
    std::fs::write(&card, absolute.as_os_str().as_encoded_bytes())
        .with_context(|| format!("writing {}", card.display()))
}

/// The scenario file run `run_id` plays, if its card is there.
pub fn read_scenario_card(run_id: &str) -> Option<std::path::PathBuf> {
    let text = std::fs::read_to_string(scenario_card(run_id)).ok()?;
    Some(std::path::PathBuf::from(text))
}

/// Removes every file iceoryx2 left for run `run_id` (it keeps a small global
/// management segment per prefix even after a clean stop, and a SIGKILLed process
/// leaves its segments behind). Call only when no process of the run is alive.
/// Returns how many files were removed.
pub fn remove_namespace_files(run_id: &str) -> usize {
    let prefix = format!("{PREFIX}{}_", sanitize_run_id(run_id));
    let owner = owner_file(run_id);
    let ours = |e: &std::fs::DirEntry| {
        e.file_name().to_string_lossy().starts_with(&prefix) && e.path() != owner
    };
    let mut removed = 0;
    let mut remove = |path: &std::path::Path| {
        let ok = if path.is_dir() {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
        removed += ok.is_ok() as usize;
    };
    for dir in [
        "/dev/shm".to_string(),
        ICEORYX2_ROOT.to_string(),
        format!("{ICEORYX2_ROOT}/services"),
        format!("{ICEORYX2_ROOT}/nodes"),
    ] {
        for e in std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| ours(e))
        {
            remove(&e.path());
        }
    }
    // Node directories are named by node id and hold prefixed files.
    for node_dir in std::fs::read_dir(format!("{ICEORYX2_ROOT}/nodes"))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_dir())
    {
        let entries: Vec<_> = std::fs::read_dir(node_dir.path())
            .into_iter()
            .flatten()
            .flatten()
            .collect();
        if !entries.is_empty() && entries.iter().all(&ours) {
            remove(&node_dir.path());
        }
    }
    removed
}

/// Send helper: copies a payload into a loaned sample and sends it.
pub fn send<S: Flavour, T: std::fmt::Debug + ZeroCopySend + Copy>(
    publisher: &Publisher<S, T, ()>,
    value: T,
) -> Result<()> {
    publisher
        .send_copy(value)
        .map(|_| ())
        .map_err(|e| anyhow!("send: {e:?}"))
        .context("publishing a sample")
}
