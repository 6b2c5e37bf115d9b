//! The iceoryx2 layer shared by every process of a run: the run's namespace and
//! its services, opened with one set of QoS (whoever creates a
//! service fixes its QoS, so every process must open it identically).
//!
//! The channels and their QoS come from the channel table ([`crate::channel::rows`]).

use crate::channel::{Channel, Message, Row, Topology, Visit, Wake};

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
    /// Plant rate (sizes subscriber buffers).
    pub tick_rate_hz: f64,
    /// The batteries and graph the channel table sizes the services by (and
    /// publishers, subscribers and nodes by their number).
    topology: Topology,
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
    /// The namespace of run `run_id` of scenario `v`.
    pub fn of_run(run_id: &str, v: &bess_config::ValidScenario) -> Result<Namespace> {
        let mut ns = Namespace::new(run_id, v.len(), v.scenario.time.tick_rate_hz)?;
        ns.topology = Topology::of(v);
        Ok(ns)
    }

    /// A namespace sized for `batteries` batteries `1..=batteries` without a graph
    /// (benchmarks, ping-pongs and liveness checks: no edge services).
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
        let ids: Vec<u32> = (1..=batteries as u32).collect();
        Ok(Namespace {
            run_id,
            tick_rate_hz,
            topology: Topology::new(ids, vec![Vec::new(); batteries]),
            config,
        })
    }

    /// How many batteries the run has.
    pub fn batteries(&self) -> usize {
        self.topology.ids.len()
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
        self.batteries() + 4 + OBSERVERS
    }

    /// The QoS every process opens the services an agent touches with (the agent
    /// contract's table; all have history 0 and safe overflow), in table order.
    pub fn agent_qos(&self, id: u32) -> Vec<Qos> {
        struct Collect<'a>(&'a Namespace, u32, Vec<Qos>);
        impl Visit for Collect<'_> {
            type Error = std::convert::Infallible;
            fn row<T: Message>(&mut self, row: Row) -> std::result::Result<(), Self::Error> {
                let ns = self.0;
                if row.touches_agent(&ns.topology, self.1) {
                    self.2.push(Qos {
                        service: row.channel.topic(),
                        kind: "publish-subscribe",
                        publishers: row.publishers,
                        subscribers: row.readers + OBSERVERS,
                        max_nodes: ns.max_nodes(),
                        buffer: stall_buffer(ns.tick_rate_hz, row.per_tick),
                    });
                    if let Some(wake) = row
                        .wakes
                        .filter(|w| *w == Wake::Plant || *w == Wake::Agent(self.1))
                    {
                        self.2.push(Qos {
                            service: wake.topic(),
                            kind: "event",
                            publishers: ns.notifiers(wake) + OBSERVERS,
                            subscribers: 1 + OBSERVERS,
                            max_nodes: ns.max_nodes(),
                            buffer: 0,
                        });
                    }
                }
                Ok(())
            }
        }
        let mut c = Collect(self, id, Vec::new());
        let _ = self.rows(&mut c);
        c.2
    }

    /// Visits the channel table ([`crate::channel::rows`]) sized for this run.
    pub fn rows<V: Visit>(&self, v: &mut V) -> std::result::Result<(), V::Error> {
        crate::channel::rows(&self.topology, v)
    }

    /// The row of `channel` in this run's table, checked to carry `T`.
    pub fn row_of<T: Message>(&self, channel: Channel) -> Result<Row> {
        struct Find(Channel, Option<Row>, Option<&'static str>);
        impl Visit for Find {
            type Error = std::convert::Infallible;
            fn row<U: Message>(&mut self, row: Row) -> std::result::Result<(), Self::Error> {
                if row.channel == self.0 {
                    self.1 = Some(row);
                    self.2 = Some(U::IPC_TYPE_NAME);
                }
                Ok(())
            }
        }
        let mut f = Find(channel, None, None);
        let _ = self.rows(&mut f);
        match (f.1, f.2) {
            (Some(row), Some(name)) if name == T::IPC_TYPE_NAME => Ok(row),
            (Some(_), Some(name)) => Err(anyhow!(
                "{channel} carries {name}, not {}",
                T::IPC_TYPE_NAME
            )),
            _ => Err(anyhow!("{channel} is no channel of this run")),
        }
    }

    /// The service of one row, opened (or created) with the QoS every process uses.
    pub fn service<T: Message, S: Flavour>(
        &self,
        node: &Node<S>,
        row: &Row,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>> {
        let name = row.channel.topic();
        let service: ServiceName = name
            .as_str()
            .try_into()
            .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(row.publishers)
            .max_subscribers(row.readers + OBSERVERS)
            .max_nodes(self.max_nodes())
            .subscriber_max_buffer_size(stall_buffer(self.tick_rate_hz, row.per_tick))
            .history_size(0)
            // Overwrite the oldest on overflow: a stalled or killed reader never
            // blocks a writer (RetryUntilDelivered without overflow would).
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow!("opening service {name}: {e:?}"))
    }

    /// A publisher on `channel`, which must carry `T`.
    pub fn publisher<T: Message, S: Flavour>(
        &self,
        node: &Node<S>,
        channel: Channel,
    ) -> Result<Publisher<S, T, ()>> {
        let row = self.row_of::<T>(channel)?;
        self.row_publisher(node, &row)
    }

    /// A subscriber on `channel`, which must carry `T`.
    pub fn subscriber<T: Message, S: Flavour>(
        &self,
        node: &Node<S>,
        channel: Channel,
    ) -> Result<Subscriber<S, T, ()>> {
        let row = self.row_of::<T>(channel)?;
        self.row_subscriber(node, &row)
    }

    /// A publisher on the service of `row` (a table consumer's [`Visit`]).
    pub fn row_publisher<T: Message, S: Flavour>(
        &self,
        node: &Node<S>,
        row: &Row,
    ) -> Result<Publisher<S, T, ()>> {
        self.service::<T, S>(node, row)?
            .publisher_builder()
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", row.channel))
    }

    /// A subscriber on the service of `row` (a table consumer's [`Visit`]).
    pub fn row_subscriber<T: Message, S: Flavour>(
        &self,
        node: &Node<S>,
        row: &Row,
    ) -> Result<Subscriber<S, T, ()>> {
        self.service::<T, S>(node, row)?
            .subscriber_builder()
            .buffer_size(stall_buffer(self.tick_rate_hz, row.per_tick))
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", row.channel))
    }

    /// Who may notify `wake`: the plant wakes an agent; every agent the plant.
    fn notifiers(&self, wake: Wake) -> usize {
        match wake {
            Wake::Agent(_) => 1,
            Wake::Plant => self.batteries(),
        }
    }

    fn event<S: Flavour>(
        &self,
        node: &Node<S>,
        wake: Wake,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
        let name = wake.topic();
        let service: ServiceName = name
            .as_str()
            .try_into()
            .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
        node.service_builder(&service)
            .event()
            .max_notifiers(self.notifiers(wake) + OBSERVERS)
            .max_listeners(1 + OBSERVERS)
            .max_nodes(self.max_nodes())
            .open_or_create()
            .map_err(|e| anyhow!("opening event service {name}: {e:?}"))
    }

    pub fn wake_notifier<S: Flavour>(&self, node: &Node<S>, wake: Wake) -> Result<Notifier<S>> {
        self.event(node, wake)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", wake.topic()))
    }

    pub fn wake_listener<S: Flavour>(&self, node: &Node<S>, wake: Wake) -> Result<Listener<S>> {
        self.event(node, wake)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("{}: {e:?}", wake.topic()))
    }
}

/// Where iceoryx2 keeps its files besides `/dev/shm`.
pub const ICEORYX2_ROOT: &str = "/tmp/iceoryx2";

/// The start of every file name of a run's namespace: `bess_<run id>_`.
pub const PREFIX: &str = "bess_";

/// The file whose lock says who owns run `run_id` (`bess_run::owner`): among the
/// run's namespace files, with their prefix, but removed only by its owner (the
/// lock goes with it), never by [`remove_namespace_files`].
pub fn owner_file(run_id: &str) -> std::path::PathBuf {
    std::path::Path::new(ICEORYX2_ROOT).join(format!("{PREFIX}{}_owner", sanitize_run_id(run_id)))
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
