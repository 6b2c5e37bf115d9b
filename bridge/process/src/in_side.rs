//! The in side: zenoh → iceoryx2. zenoh's receiving thread (a callback, with
//! thread-safe iceoryx2 ports) takes the streams to this host in order, relays
//! (on the plant's host) what another host reads, publishes what this host reads
//! into its iceoryx2 service (one [`Inlet`] per channel, opened for its payload
//! type by a table visitor) and then wakes the reader.

use crate::plan::{is_run_stop, Plan, RouteSet};
use crate::session::Shared;
use anyhow::{anyhow, Result};
use bess_bridge::{frame, frames, open_envelope, origin, sender_of_key};
use bess_bus::{Channel, IpcThreadsafe, Message, Namespace, Row, SupervisionMsg, Visit, Wake};
use bess_config::Placement;
use iceoryx2::node::Node;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use std::any::Any;
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::Ordering;
use zenoh::Wait;

/// A local service the in side publishes into, whatever its payload.
/// Its ports are thread-safe: they publish from zenoh's receiving thread.
pub(crate) trait Inlet: Send {
    /// The wake-up its reader waits on, given once a sample is in.
    fn wakes(&self) -> Option<Wake>;
    /// Decodes and publishes one sample; returns whether it is the run's stop.
    fn publish(&self, cdr: &[u8]) -> Result<bool>;
    fn as_any(&self) -> &dyn Any;
}

/// The publisher of one row, of payload `T`.
struct Publish<T: Message> {
    channel: Channel,
    wakes: Option<Wake>,
    publisher: Publisher<IpcThreadsafe, T, ()>,
}

impl<T: Message> Inlet for Publish<T> {
    fn wakes(&self) -> Option<Wake> {
        self.wakes
    }

    fn publish(&self, cdr: &[u8]) -> Result<bool> {
        let topic = self.channel.topic();
        let msg: T = bess_bus::schema::decode(cdr, &topic)?;
        bess_bus::send(&self.publisher, msg).map_err(|e| anyhow!("{topic}: {e:#}"))?;
        Ok(is_run_stop(&msg))
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// How an inlet of a row's payload type is opened.
type OpenInlet = fn(&Namespace, &Node<IpcThreadsafe>, &Row) -> Result<Box<dyn Inlet>>;

fn open_publish<T: Message>(
    ns: &Namespace,
    node: &Node<IpcThreadsafe>,
    row: &Row,
) -> Result<Box<dyn Inlet>> {
    Ok(Box::new(Publish::<T> {
        channel: row.channel,
        wakes: row.wakes,
        publisher: ns.row_publisher::<T, IpcThreadsafe>(node, row)?,
    }))
}

/// The table visitor: the rows of the channels this host publishes remote
/// samples into, each with the opener of its payload type.
struct Inlets<'a> {
    wanted: &'a [Channel],
    found: BTreeMap<Channel, (Row, OpenInlet)>,
}

impl Visit for Inlets<'_> {
    type Error = std::convert::Infallible;

    fn row<T: Message>(&mut self, row: Row) -> Result<(), Self::Error> {
        if self.wanted.contains(&row.channel) {
            self.found.insert(row.channel, (row, open_publish::<T>));
        }
        Ok(())
    }
}

/// The inlets of `channels`, opened in that order.
fn open_inlets(
    ns: &Namespace,
    node: &Node<IpcThreadsafe>,
    channels: &[Channel],
) -> Result<HashMap<Channel, Box<dyn Inlet>>> {
    let mut inlets = Inlets {
        wanted: channels,
        found: BTreeMap::new(),
    };
    let _ = ns.rows(&mut inlets);
    channels
        .iter()
        .map(|&c| {
            let (row, open) = inlets
                .found
                .get(&c)
                .ok_or_else(|| anyhow!("{c} is not carried between hosts"))?;
            Ok((c, open(ns, node, row)?))
        })
        .collect()
}

/// The wake-ups given here to the local reader of a remote sample.
struct Wakes(Vec<(Wake, Notifier<IpcThreadsafe>)>);

impl Wakes {
    fn notify(&self, wake: Wake) {
        if let Some((_, n)) = self.0.iter().find(|(w, _)| *w == wake) {
            let _ = n.notify();
        }
    }
}

/// The receiving side: what zenoh's callback publishes into this host's
/// services (and, on the plant's host, relays to the other hosts).
pub(crate) struct Inward {
    placement: Placement,
    me: usize,
    set: RouteSet,
    inlets: HashMap<Channel, Box<dyn Inlet>>,
    wakes: Wakes,
    shared: Shared,
    /// The first error of a callback (the run then ends with it).
    pub failed: Option<anyhow::Error>,
}

impl Inward {
    /// The in side of host `me`: its node, a publisher per channel it receives,
    /// a notifier per wake-up it gives.
    pub fn open(
        ns: &Namespace,
        plan: &Plan,
        p: &Placement,
        me: usize,
        shared: Shared,
    ) -> Result<Inward> {
        let node =
            ns.node_of::<IpcThreadsafe>(&format!("bess_bridge_in_{}", std::process::id()))?;
        let inlets = open_inlets(ns, &node, &plan.in_channels)?;
        let wakes = plan
            .gives
            .iter()
            .map(|&w| Ok((w, ns.wake_notifier(&node, w)?)))
            .collect::<Result<_>>()?;
        Ok(Inward {
            placement: p.clone(),
            me,
            set: plan.set.clone(),
            inlets,
            wakes: Wakes(wakes),
            shared,
            failed: None,
        })
    }

    /// The publisher of this host's supervision service, if it receives remote
    /// supervision (the port the other launchers' notices come by).
    pub fn supervision(&self) -> Option<&Publisher<IpcThreadsafe, SupervisionMsg, ()>> {
        let inlet = self.inlets.get(&Channel::Supervision)?;
        let publish = inlet.as_any().downcast_ref::<Publish<SupervisionMsg>>()?;
        Some(&publish.publisher)
    }

    /// One batch from the host whose stream `key` is: relays first (on the plant's
    /// host) what other hosts read, then publishes what this host reads, each
    /// sample before its reader's wake-up.
    pub fn batch(&self, key: &str, batch: &[u8]) -> Result<()> {
        let counts = &self.shared.counts;
        self.shared.ending.saw_sample();
        let known = sender_of_key(key)
            .and_then(|n| self.placement.index_of(n))
            .is_some();
        if !known {
            counts.refused.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let Sorted { relay, local } = self.sort(batch);
        // What goes on first: a sample published here can wake the plant, whose
        // next measurement must not overtake what this batch relays.
        for (x, batch) in relay {
            if let Some(link) = self.shared.links.get(&x) {
                link.put(batch)
                    .wait()
                    .map_err(|e| anyhow!("relaying to {}: {e}", self.placement.hosts[x].name))?;
            }
        }
        self.publish(local)
    }

    /// Splits a batch into what goes on to other hosts and what this host reads.
    fn sort<'b>(&self, batch: &'b [u8]) -> Sorted<'b> {
        let (p, me, counts) = (&self.placement, self.me, &self.shared.counts);
        let mut relay: BTreeMap<usize, Vec<u8>> = BTreeMap::new();
        let mut local: Vec<(Channel, &[u8])> = Vec::new();
        for one in frames(batch) {
            counts.received.fetch_add(1, Ordering::Relaxed);
            let parsed = one.ok().and_then(|one| {
                let (c, cdr) = open_envelope(one).ok()?;
                let sender = sender_of(c, cdr).ok()?;
                Some((one, c, cdr, origin(p, sender)?, sender))
            });
            let Some((one, c, cdr, g, sender)) = parsed else {
                counts.refused.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            if me == p.plant {
                for &x in self.shared.links.keys() {
                    if x != g && self.set.contains(&(g, x, c, sender)) {
                        frame(relay.entry(x).or_default(), one);
                        counts.relayed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            if self.set.contains(&(g, me, c, sender)) {
                local.push((c, cdr));
            }
        }
        Sorted { relay, local }
    }

    /// Publishes what this host reads, each sample before its reader's wake-up.
    fn publish(&self, local: Vec<(Channel, &[u8])>) -> Result<()> {
        let counts = &self.shared.counts;
        for (c, cdr) in local {
            let Some(inlet) = self.inlets.get(&c) else {
                counts.refused.fetch_add(1, Ordering::Relaxed);
                continue;
            };
            let stop = inlet.publish(cdr)?;
            counts.published.fetch_add(1, Ordering::Relaxed);
            // Published first, then the reader is woken.
            if let Some(wake) = inlet.wakes() {
                self.wakes.notify(wake);
            }
            if stop {
                self.shared.ending.saw_stop();
            }
        }
        Ok(())
    }
}

/// A batch from another host, sorted.
struct Sorted<'b> {
    /// What goes on to other hosts (on the plant's host), per host, in the order
    /// it came.
    relay: BTreeMap<usize, Vec<u8>>,
    /// What this host reads, published once the relays are on the wire.
    local: Vec<(Channel, &'b [u8])>,
}

/// The header sender of an envelope's sample, without publishing it.
fn sender_of(c: Channel, cdr: &[u8]) -> Result<u32> {
    let topic = c.topic();
    // Every layout starts with the header: decode just it.
    let h: bess_bus::Header = bess_bus::schema::decode(cdr, &topic)?;
    Ok(h.sender)
}
