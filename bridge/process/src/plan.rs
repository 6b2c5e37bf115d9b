//! What this host's bridge carries, from [`bess_bridge::routes`]: every route of
//! the placement, where each local sender's samples go, which local services it
//! drains and which it publishes into, and which wake-ups it listens to and gives.

use bess_bridge::routes;
use bess_bus::{Channel, MeasurementMsg, Message, Wake};
use bess_config::{Placement, ValidScenario};
use std::collections::{BTreeMap, HashSet};

/// Every (origin host, reading host, channel, sender) a placement routes.
pub(crate) type RouteSet = HashSet<(usize, usize, Channel, u32)>;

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

/// What host `me`'s bridge does in a run.
pub(crate) struct Plan {
    pub set: RouteSet,
    /// The hosts it has a stream to: every other host from the plant's, the
    /// plant's from any other.
    pub peers: Vec<usize>,
    /// Where each local sender's samples go: the plant's host sends to every
    /// reading host; another host sends everything to the plant's host.
    pub destinations: BTreeMap<(Channel, u32), Vec<usize>>,
    /// The local services it drains, in channel order.
    pub out_channels: Vec<Channel>,
    /// The local services it publishes remote samples into, in channel order.
    pub in_channels: Vec<Channel>,
    /// The wake-ups listened to here: the far side's reader needs one.
    pub listen_to: Vec<Wake>,
    /// The wake-ups given here to the local reader of a remote sample.
    pub gives: Vec<Wake>,
}

impl Plan {
    pub fn of(v: &ValidScenario, p: &Placement, me: usize) -> Plan {
        let set = route_set(v, p);
        let peers: Vec<usize> = if me == p.plant {
            (0..p.hosts.len()).filter(|&x| x != me).collect()
        } else {
            vec![p.plant]
        };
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
        let (listen_to, gives) = wakes(v, p, me);
        Plan {
            set,
            peers,
            destinations,
            out_channels,
            in_channels,
            listen_to,
            gives,
        }
    }
}

/// The wake-ups host `me`'s bridge listens to (the plant's host: the plant's
/// wakes of each remote agent; another host: its agents' wake of the plant) and
/// gives (the plant's host: the plant's; another host: each of its agents').
fn wakes(v: &ValidScenario, p: &Placement, me: usize) -> (Vec<Wake>, Vec<Wake>) {
    let agents = |here: bool| -> Vec<Wake> {
        v.ids
            .iter()
            .copied()
            .filter(|&id| (p.host_of(id) == Some(me)) == here)
            .map(Wake::Agent)
            .collect()
    };
    if me == p.plant {
        (agents(false), vec![Wake::Plant])
    } else {
        (vec![Wake::Plant], agents(true))
    }
}

/// Whether a sample is the run's stop: the plant's measurement that says so.
pub(crate) fn is_run_stop<T: Message>(msg: &T) -> bool {
    (msg as &dyn std::any::Any)
        .downcast_ref::<MeasurementMsg>()
        .is_some_and(|m| m.stop == 1)
}
