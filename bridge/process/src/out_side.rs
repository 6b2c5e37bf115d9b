//! The out side: iceoryx2 → zenoh. A thread of ours waits for the local wake-ups
//! that mean "a sample for another host is there", drains the local services of
//! the channels that leave this host (one [`Outlet`] each, opened for its payload
//! type by a table visitor), and puts one batch per destination host and pass.

use crate::plan::{is_run_stop, Plan};
use crate::session::Shared;
use anyhow::{anyhow, Result};
use bess_bridge::{envelope, frame};
use bess_bus::{Channel, Ipc, Message, Namespace, Row, Visit};
use bess_config::Placement;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{CallbackProgression, WaitSet};
use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::time::Duration;
use zenoh::Wait;

/// One sample taken from a local service, encoded for the wire.
struct Taken {
    channel: Channel,
    sender: u32,
    bytes: Vec<u8>,
    stop: bool,
}

/// A local service the out side drains, whatever its payload.
trait Outlet {
    /// Whether its samples wake a reader on the far side (sent after the rest).
    fn wakes(&self) -> bool;
    /// Takes every sample waiting, each as its envelope.
    fn take(&self, out: &mut Vec<Taken>) -> Result<()>;
}

/// The subscriber of one row, of payload `T`.
struct Drain<T: Message> {
    channel: Channel,
    wakes: bool,
    subscriber: Subscriber<Ipc, T, ()>,
}

impl<T: Message> Outlet for Drain<T> {
    fn wakes(&self) -> bool {
        self.wakes
    }

    fn take(&self, out: &mut Vec<Taken>) -> Result<()> {
        let channel = self.channel;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| anyhow!("{channel}: receive: {e:?}"))?
        {
            let msg = *s.payload();
            drop(s);
            let cdr = bess_bus::schema::encode(&msg)?;
            out.push(Taken {
                channel,
                sender: msg.header().sender,
                bytes: envelope(channel, &cdr)
                    .ok_or_else(|| anyhow!("{channel} is not carried"))?,
                stop: is_run_stop(&msg),
            });
        }
        Ok(())
    }
}

/// How an outlet of a row's payload type is opened.
type OpenOutlet = fn(&Namespace, &Node<Ipc>, &Row) -> Result<Box<dyn Outlet>>;

fn open_drain<T: Message>(ns: &Namespace, node: &Node<Ipc>, row: &Row) -> Result<Box<dyn Outlet>> {
    Ok(Box::new(Drain::<T> {
        channel: row.channel,
        wakes: row.wakes.is_some(),
        subscriber: ns.row_subscriber::<T, Ipc>(node, row)?,
    }))
}

/// The table visitor: the rows of the channels this host drains, each with the
/// opener of its payload type.
struct Outlets<'a> {
    wanted: &'a [Channel],
    found: BTreeMap<Channel, (Row, OpenOutlet)>,
}

impl Visit for Outlets<'_> {
    type Error = std::convert::Infallible;

    fn row<T: Message>(&mut self, row: Row) -> Result<(), Self::Error> {
        if self.wanted.contains(&row.channel) {
            self.found.insert(row.channel, (row, open_drain::<T>));
        }
        Ok(())
    }
}

/// The outlets of `channels`, opened in that order.
fn open_outlets(
    ns: &Namespace,
    node: &Node<Ipc>,
    channels: &[Channel],
) -> Result<Vec<Box<dyn Outlet>>> {
    let mut outlets = Outlets {
        wanted: channels,
        found: BTreeMap::new(),
    };
    let _ = ns.rows(&mut outlets);
    channels
        .iter()
        .map(|c| {
            let (row, open) = outlets
                .found
                .get(c)
                .ok_or_else(|| anyhow!("{c} is not carried between hosts"))?;
            open(ns, node, row)
        })
        .collect()
}

/// Runs the out side of host `me` until the bridge's end: opens its ports, says
/// it is ready, and passes until [`crate::session::Ending::done`].
pub(crate) fn run(
    ns: &Namespace,
    plan: &Plan,
    p: &Placement,
    me: usize,
    shared: &Shared,
) -> Result<()> {
    let node = ns.node(&format!("bess_bridge_out_{}", std::process::id()))?;
    let outlets = open_outlets(ns, &node, &plan.out_channels)?;
    let listeners: Vec<Listener<Ipc>> = plan
        .listen_to
        .iter()
        .map(|&w| ns.wake_listener(&node, w))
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
        "bess-bridge: host {} ready on tcp/{} ({} peer(s))",
        p.hosts[me].name,
        p.hosts[me].endpoint,
        plan.peers.len()
    );
    let mut pass = Pass::default();
    while !shared.ending.done() {
        if node.wait(Duration::ZERO).is_err() {
            shared.ending.quit.store(true, Ordering::Relaxed);
            break;
        }
        wait_for_wakes(&waitset, &listeners);
        let batches = pass.take(&outlets, plan, shared)?;
        send(batches, p, shared)?;
    }
    Ok(())
}

/// Any of the wakes (the plant wakes each remote agent in turn), at most a
/// millisecond; the notifications are consumed.
fn wait_for_wakes(waitset: &WaitSet<Ipc>, listeners: &[Listener<Ipc>]) {
    let _ = waitset.wait_and_process_once_with_timeout(
        |_| CallbackProgression::Continue,
        Duration::from_millis(1),
    );
    for l in listeners {
        let _ = l.try_wait(|_| {});
    }
}

/// One pass's samples (the buffers are kept between passes).
#[derive(Default)]
struct Pass {
    /// The samples that wake a reader on the far side.
    first: Vec<Taken>,
    rest: Vec<Taken>,
}

impl Pass {
    /// Drains every outlet, the samples that wake a reader first, and frames them
    /// into one batch per destination host: those last, after the rest.
    fn take(
        &mut self,
        outlets: &[Box<dyn Outlet>],
        plan: &Plan,
        shared: &Shared,
    ) -> Result<BTreeMap<usize, Vec<u8>>> {
        for o in outlets.iter().filter(|o| o.wakes()) {
            o.take(&mut self.first)?;
        }
        for o in outlets.iter().filter(|o| !o.wakes()) {
            o.take(&mut self.rest)?;
        }
        let mut batches: BTreeMap<usize, Vec<u8>> = BTreeMap::new();
        for t in self.rest.drain(..).chain(self.first.drain(..)) {
            shared.ending.saw_sample();
            for &to in plan
                .destinations
                .get(&(t.channel, t.sender))
                .into_iter()
                .flatten()
            {
                frame(batches.entry(to).or_default(), &t.bytes);
                shared.counts.sent.fetch_add(1, Ordering::Relaxed);
            }
            if t.stop {
                shared.ending.saw_stop();
            }
        }
        Ok(batches)
    }
}

/// One put per host and pass, the samples in the order of the batch.
fn send(batches: BTreeMap<usize, Vec<u8>>, p: &Placement, shared: &Shared) -> Result<()> {
    for (to, batch) in batches {
        if let Some(link) = shared.links.get(&to) {
            link.put(batch)
                .wait()
                .map_err(|e| anyhow!("sending to {}: {e}", p.hosts[to].name))?;
        }
    }
    Ok(())
}
