//! bess-bridge: what a run spread over hosts sends between them, free of I/O.
//!
//! Inside a host every process shares iceoryx2; across hosts one bridge per host
//! carries samples (over zenoh: the `bess-bridge` binary in `process/`). Which
//! samples is decided here, from the channel table ([`bess_bus::rows`]) and the
//! scenario's [`Placement`]: a sample goes from host X to host Y when its
//! publisher role runs on X and one of its reader roles on Y. Publishers: the plant
//! publishes measurements; each agent its setpoints, its edge messages, its events
//! and its telemetry. Readers: each agent its own measurement and its neighbours'
//! edge messages; the plant the setpoints; the recorder (on the plant's host)
//! everything it logs. A bridge forwards only samples whose header sender is one
//! of its own host's (so what it publishes for a remote sender never goes back),
//! and wakes the reader after the sample is in ([`Route::wake`], the row's
//! wake-up). Supervision crosses too: the plant's requests (kill or start a
//! battery's agent) go to every agent host, whose launcher
//! ([`bess_bus::host_launcher_id`]) answers with its crash, respawn and give-up
//! notices. The plant's ticks and the recorder's channels stay on the plant's
//! host. A row added to the table crosses hosts by its roles, with no code here.

#![forbid(unsafe_code)]

use bess_bus::{
    host_launcher_id, Channel, Message, Role, Row, Topology, Visit, Wake, PLANT_ID, RECORDER_ID,
};
use bess_config::{Placement, ValidScenario};
use std::sync::OnceLock;

/// What host `from`'s bridge sends to host `to` on one channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Route {
    pub channel: Channel,
    /// Header senders whose samples it forwards (sorted).
    pub senders: Vec<u32>,
    /// The wake-up the far side's bridge notifies once the sample is published.
    pub wake: Option<Wake>,
}

/// Everything host `from` sends host `to` (indices into `p.hosts`), in channel
/// order (the table's, each family's channels by battery id); empty for a host to
/// itself. Derived from the channel table ([`bess_bus::rows`]): a row's sample
/// goes from `from` to `to` when its publisher role runs on `from` and a reader
/// role on `to` (where each role runs: `Hosts`).
pub fn routes(v: &ValidScenario, p: &Placement, from: usize, to: usize) -> Vec<Route> {
    if from == to || from >= p.hosts.len() || to >= p.hosts.len() {
        return Vec::new();
    }
    let mut routing = Routing {
        hosts: Hosts::new(v, p),
        from,
        to,
        family: None,
        group: 0,
        out: Vec::new(),
    };
    let topology = routing.hosts.topology.clone();
    let _ = bess_bus::rows(&topology, &mut routing);
    // The table's order, a family's channels (one per battery) by battery id.
    routing.out.sort_by_key(|(group, id, _)| (*group, *id));
    routing.out.into_iter().map(|(_, _, r)| r).collect()
}

/// Where the table's roles run in a placement.
struct Hosts<'a> {
    p: &'a Placement,
    /// Each host's batteries, sorted.
    agents: Vec<Vec<u32>>,
    topology: Topology,
}

impl<'a> Hosts<'a> {
    fn new(v: &ValidScenario, p: &'a Placement) -> Hosts<'a> {
        let agents = (0..p.hosts.len())
            .map(|x| {
                let mut ids: Vec<u32> = v
                    .ids
                    .iter()
                    .copied()
                    .filter(|&id| p.host_of(id) == Some(x))
                    .collect();
                ids.sort_unstable();
                ids
            })
            .collect();
        Hosts {
            p,
            agents,
            topology: Topology::of(v),
        }
    }

    /// The header senders (sorted) of what `role` publishes on host `x`: the plant
    /// and the recorder on the plant's host, each agent on its host; the
    /// supervisors are the plant on its host and each other host's launcher.
    fn publishers(&self, role: Role, x: usize) -> Vec<u32> {
        let plant_host = x == self.p.plant;
        match role {
            Role::Plant if plant_host => vec![PLANT_ID],
            Role::Recorder if plant_host => vec![RECORDER_ID],
            Role::Agent(id) if self.p.host_of(id) == Some(x) => vec![id],
            Role::Agents => self.agents[x].clone(),
            Role::Supervisors if plant_host => vec![PLANT_ID],
            Role::Supervisors => vec![host_launcher_id(x)],
            _ => Vec::new(),
        }
    }

    /// Whether `role` reads on host `to` what is published on host `from`: each
    /// agent on its host, the neighbours of an agent on theirs, the plant, the
    /// recorder and the observers on the plant's host; supervision flows only
    /// between the plant's host and each other host (every host has a launcher).
    fn reads(&self, role: Role, from: usize, to: usize) -> bool {
        let plant_host = to == self.p.plant;
        match role {
            Role::Agent(id) => self.p.host_of(id) == Some(to),
            Role::Neighbours(id) => self
                .topology
                .neighbours_of(id)
                .iter()
                .any(|&n| self.p.host_of(n) == Some(to)),
            Role::Agents => !self.agents[to].is_empty(),
            Role::Plant | Role::Recorder | Role::Observers => plant_host,
            Role::Supervisors => plant_host || from == self.p.plant,
        }
    }
}

/// The table visitor of [`routes`]: the route of each row from one host to another.
struct Routing<'a> {
    hosts: Hosts<'a>,
    from: usize,
    to: usize,
    /// The wire tag of the last row's channel, and which group of the table (a
    /// fixed channel, or a family of one per battery) it is.
    family: Option<u8>,
    group: usize,
    out: Vec<(usize, u32, Route)>,
}

impl Visit for Routing<'_> {
    type Error = std::convert::Infallible;

    fn row<T: Message>(&mut self, row: Row) -> Result<(), Self::Error> {
        let (tag, id) = row.channel.code();
        if self.family.is_some_and(|f| f != tag) {
            self.group += 1;
        }
        self.family = Some(tag);
        let senders = self.hosts.publishers(row.from, self.from);
        // The recorder, on the plant's host, logs every recorded channel.
        let read = self.hosts.reads(row.to, self.from, self.to)
            || (row.recorded && self.to == self.hosts.p.plant);
        if !senders.is_empty() && read {
            let route = Route {
                channel: row.channel,
                senders,
                wake: row.wakes,
            };
            self.out.push((self.group, id, route));
        }
        Ok(())
    }
}

/// The zenoh key host `from` puts on for host `to` (host names), in run `run_id`:
/// one ordered stream per pair, so a sample never overtakes one sent before it.
pub fn link_key(run_id: &str, from: &str, to: &str) -> String {
    format!("bess/{run_id}/link/{from}/{to}")
}

/// What host `me` subscribes to: every stream to it.
pub fn inbox_key(run_id: &str, me: &str) -> String {
    format!("bess/{run_id}/link/*/{me}")
}

/// The liveliness token a host's bridge holds while it runs: the plant's host
/// sees it go when the host does (its process ended, its link closed or timed out).
pub fn host_token(run_id: &str, name: &str) -> String {
    format!("bess/{run_id}/host/{name}")
}

/// The host name of a [`host_token`].
pub fn host_of_token(key: &str) -> Option<&str> {
    key.rsplit('/').next()
}

/// The zenoh key host `name`'s bridge answers with the scenario it plays (its
/// effective one, overrides included), so that the plant's host can refuse a
/// host that plays another ([`scenario_difference`]).
pub fn scenario_key(run_id: &str, name: &str) -> String {
    format!("bess/{run_id}/scenario/{name}")
}

/// Where two hosts' scenarios differ: the first field (a path such as
/// `time.tick_rate_hz` or `battery[2].soc0`, as the TOML spells it) with its value here and there;
/// `None` when they agree. The horizon (`time.horizon`, what `--ticks` changes) may
/// differ: the plant's host decides when the run stops and tells every agent.
pub fn scenario_difference(
    here: &bess_config::Scenario,
    there: &serde_json::Value,
) -> Option<(String, String, String)> {
    let mut here = serde_json::to_value(here).unwrap_or(serde_json::Value::Null);
    let mut there = there.clone();
    for v in [&mut here, &mut there] {
        if let Some(time) = v.get_mut("time").and_then(|t| t.as_object_mut()) {
            time.remove("horizon");
        }
    }
    first_difference(&here, &there, String::new())
}

fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: String,
) -> Option<(String, String, String)> {
    use serde_json::Value::{Array, Object};
    let at = |key: &str| {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    };
    match (a, b) {
        (Object(x), Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let none = serde_json::Value::Null;
                first_difference(x.get(k).unwrap_or(&none), y.get(k).unwrap_or(&none), at(k))
            })
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q, format!("{path}[{i}]"))),
        (Array(x), Array(y)) => Some((
            format!("the number of {path} entries"),
            x.len().to_string(),
            y.len().to_string(),
        )),
        _ if a == b => None,
        _ => Some((path, a.to_string(), b.to_string())),
    }
}

/// The sending host's name in a [`link_key`].
pub fn sender_of_key(key: &str) -> Option<&str> {
    let mut parts = key.rsplitn(3, '/');
    let _to = parts.next()?;
    parts.next()
}

/// Whether a row's roles can put its publisher and a reader on different hosts:
/// not when both run on the plant's host (the plant, the recorder, the observers).
fn crosses_hosts(row: &Row) -> bool {
    let home = |r: Role| matches!(r, Role::Plant | Role::Recorder | Role::Observers);
    !(home(row.from) && home(row.to))
}

/// Whether a bridge carries the channels of wire tag `tag` ([`Channel::code`]):
/// those of the table's rows that cross hosts.
fn carried(tag: u8) -> bool {
    struct Tags(Vec<u8>);
    impl Visit for Tags {
        type Error = std::convert::Infallible;
        fn row<T: Message>(&mut self, row: Row) -> Result<(), Self::Error> {
            if crosses_hosts(&row) {
                self.0.push(row.channel.code().0);
            }
            Ok(())
        }
    }
    static TAGS: OnceLock<Vec<u8>> = OnceLock::new();
    TAGS.get_or_init(|| {
        // Which rows cross does not depend on the run's size: one battery has them all.
        let mut tags = Tags(Vec::new());
        let _ = bess_bus::rows(&Topology::new(vec![1], vec![Vec::new()]), &mut tags);
        tags.0
    })
    .contains(&tag)
}

/// A sample on the wire between bridges: the channel's tag (u8), its id (u32 LE;
/// 0 for a fixed channel), both from [`Channel::code`], the sample's CDR encoding
/// (the log's own, so the header with its sequence number crosses unchanged).
/// `None` for a channel that never leaves its host.
pub fn envelope(c: Channel, cdr: &[u8]) -> Option<Vec<u8>> {
    let (tag, id) = c.code();
    if !carried(tag) {
        return None;
    }
    let mut out = Vec::with_capacity(5 + cdr.len());
    out.push(tag);
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(cdr);
    Some(out)
}

/// Why an envelope is refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EnvelopeError {
    Short(usize),
    UnknownTag(u8),
}

impl std::fmt::Display for EnvelopeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EnvelopeError::Short(n) => write!(f, "an envelope of {n} bytes (at least 5)"),
            EnvelopeError::UnknownTag(t) => write!(f, "unknown channel tag {t}"),
        }
    }
}

impl std::error::Error for EnvelopeError {}

/// The channel and the CDR bytes of an [`envelope`].
pub fn open_envelope(bytes: &[u8]) -> Result<(Channel, &[u8]), EnvelopeError> {
    let (&tag, rest) = bytes.split_first().ok_or(EnvelopeError::Short(0))?;
    let (id, cdr) = rest
        .split_first_chunk::<4>()
        .ok_or(EnvelopeError::Short(bytes.len()))?;
    let id = u32::from_le_bytes(*id);
    let c = Channel::from_code(tag, id)
        .filter(|_| carried(tag))
        .ok_or(EnvelopeError::UnknownTag(tag))?;
    Ok((c, cdr))
}

/// Appends one envelope to a batch: what one put between bridges carries (every
/// sample a pass took for that host, in order), each as its length (u32 LE) and
/// its bytes.
pub fn frame(batch: &mut Vec<u8>, envelope: &[u8]) {
    batch.extend_from_slice(&(envelope.len() as u32).to_le_bytes());
    batch.extend_from_slice(envelope);
}

/// The envelopes of a batch, in order; a batch cut short ends with an error.
pub fn frames(batch: &[u8]) -> impl Iterator<Item = Result<&[u8], EnvelopeError>> {
    let mut rest = batch;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let Some((len, tail)) = rest.split_first_chunk::<4>() else {
            let n = rest.len();
            rest = &[];
            return Some(Err(EnvelopeError::Short(n)));
        };
        let len = u32::from_le_bytes(*len) as usize;
        if tail.len() < len {
            let n = tail.len();
            rest = &[];
            return Some(Err(EnvelopeError::Short(n)));
        }
        let (one, next) = tail.split_at(len);
        rest = next;
        Some(Ok(one))
    })
}

/// Whether host `g`'s sample of `channel` from `sender` is read on host `x`.
pub fn is_routed(
    v: &ValidScenario,
    p: &Placement,
    g: usize,
    x: usize,
    channel: Channel,
    sender: u32,
) -> bool {
    routes(v, p, g, x)
        .iter()
        .any(|r| r.channel == channel && r.senders.contains(&sender))
}

/// The host a sender's samples come from: the plant's for the plant, the agent's
/// host for a battery, the launcher's host for another host's launcher.
pub fn origin(p: &Placement, sender: u32) -> Option<usize> {
    if sender == PLANT_ID {
        Some(p.plant)
    } else {
        p.host_of(sender)
            .or_else(|| (0..p.hosts.len()).find(|&x| x != p.plant && host_launcher_id(x) == sender))
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_host_with_another_scenario_is_told_by_the_first_field_that_differs() {
        let v = bess_config::from_str_with_files(
            include_str!("../../config/scenarios/default.toml"),
            "default.toml",
            &|_| None,
        )
        .expect("default");
        let same = serde_json::to_value(&v.scenario).expect("json");
        assert_eq!(scenario_difference(&v.scenario, &same), None);
        let mut other = v.scenario.clone();
        other.time.horizon *= 0.5;
        let shorter = serde_json::to_value(&other).expect("json");
        assert_eq!(
            scenario_difference(&v.scenario, &shorter),
            None,
            "the plant's host decides the horizon"
        );
        other.time.tick_rate_hz = 500.0;
        other.batteries[2].soc0 *= 0.5;
        let there = serde_json::to_value(&other).expect("json");
        let (field, here, there_value) =
            scenario_difference(&v.scenario, &there).expect("a difference");
        assert_eq!(
            field, "battery[2].soc0",
            "the first field in order (TOML spelling)"
        );
        assert_ne!(here, there_value);
        other.batteries[2].soc0 = v.scenario.batteries[2].soc0;
        let there = serde_json::to_value(&other).expect("json");
        let (field, here, there_value) =
            scenario_difference(&v.scenario, &there).expect("a difference");
        assert_eq!(field, "time.tick_rate_hz");
        assert_eq!((here.as_str(), there_value.as_str()), ("1000.0", "500.0"));
    }
    use super::*;

    fn default() -> ValidScenario {
        bess_config::from_str(
            include_str!("../../config/scenarios/default.toml"),
            "default.toml",
        )
        .expect("valid")
    }

    fn two_hosts(v: &ValidScenario) -> Placement {
        bess_config::placement(
            include_str!("../../config/hosts/default-two-hosts.toml"),
            "default-two-hosts.toml",
            v,
        )
        .expect("valid")
    }

    /// A row the table does not have yet is carried by its roles alone: a
    /// channel the plant publishes for every agent goes from the plant's host to
    /// the host with agents, from the plant, waking nobody; no bridge code names
    /// it (the channel here is a stand-in: any row with these roles).
    #[test]
    fn a_new_row_crosses_hosts_by_its_roles_alone() {
        let v = default();
        let p = two_hosts(&v);
        let new_row = Row {
            channel: Channel::LiveStats,
            from: Role::Plant,
            to: Role::Agents,
            publishers: 1,
            readers: v.len(),
            per_tick: 1,
            recorded: true,
            wakes: None,
            live: bess_bus::Live::Downsampled,
        };
        let mut routing = Routing {
            hosts: Hosts::new(&v, &p),
            from: 0,
            to: 1,
            family: None,
            group: 0,
            out: Vec::new(),
        };
        let topology = routing.hosts.topology.clone();
        let _ = bess_bus::rows(&topology, &mut routing);
        let _ = routing.row::<bess_bus::PlantTickMsg>(new_row);
        let route = routing
            .out
            .iter()
            .map(|(_, _, r)| r)
            .find(|r| r.channel == Channel::LiveStats)
            .expect("routed from the plant's host to the agents' host");
        assert_eq!((route.senders.clone(), route.wake), (vec![PLANT_ID], None));
        // Nothing goes the other way: the agents' host publishes none of it.
        routing.from = 1;
        routing.to = 0;
        routing.out.clear();
        let _ = routing.row::<bess_bus::PlantTickMsg>(new_row);
        assert!(routing.out.is_empty(), "{:?}", routing.out);
    }

    #[test]
    fn the_plant_host_and_an_agent_host_exchange_exactly_what_each_reads() {
        // default: path 1 – 2 – 3 – 4; plant, 1 and 2 on a; 3 and 4 on b.
        let v = default();
        let p = two_hosts(&v);
        let channels = |from, to| -> Vec<(Channel, Vec<u32>)> {
            routes(&v, &p, from, to)
                .into_iter()
                .map(|r| (r.channel, r.senders))
                .collect()
        };
        assert_eq!(
            channels(0, 1),
            vec![
                (Channel::Measurement(3), vec![PLANT_ID]),
                (Channel::Measurement(4), vec![PLANT_ID]),
                // Only 2 has a neighbour on b (3); 1's messages stay home.
                (Channel::Edge(2), vec![2]),
                // The plant's kill and start requests to b's launcher.
                (Channel::Supervision, vec![PLANT_ID]),
            ]
        );
        assert_eq!(
            channels(1, 0),
            vec![
                (Channel::Setpoint, vec![3, 4]),
                // The recorder on a logs every edge message, not only 3 → 2.
                (Channel::Edge(3), vec![3]),
                (Channel::Edge(4), vec![4]),
                (Channel::AgentEvent, vec![3, 4]),
                (Channel::Telemetry, vec![3, 4]),
                // b's launcher's notices: crashes, respawns, give-ups.
                (Channel::Supervision, vec![bess_bus::host_launcher_id(1)]),
            ]
        );
        assert_eq!(origin(&p, bess_bus::host_launcher_id(1)), Some(1));
        assert_eq!(
            origin(&p, bess_bus::host_launcher_id(0)),
            None,
            "a's is LAUNCHER_ID"
        );
        assert_eq!(origin(&p, bess_bus::LAUNCHER_ID), None, "stays on a");
        assert!(routes(&v, &p, 1, 1).is_empty());
        assert!(routes(&v, &p, 0, 7).is_empty());
        let wakes: Vec<_> = routes(&v, &p, 0, 1).iter().map(|r| r.wake).collect();
        assert_eq!(
            wakes,
            [Some(Wake::Agent(3)), Some(Wake::Agent(4)), None, None]
        );
    }

    #[test]
    fn envelopes_round_trip_and_refuse_what_is_not_one() {
        for c in [
            Channel::Measurement(7),
            Channel::Setpoint,
            Channel::Edge(64),
            Channel::AgentEvent,
            Channel::Telemetry,
            Channel::Supervision,
        ] {
            let e = envelope(c, b"cdr").expect("carried");
            assert_eq!(open_envelope(&e), Ok((c, &b"cdr"[..])), "{c}");
        }
        assert_eq!(envelope(Channel::PlantTick, b""), None, "stays home");
        assert_eq!(open_envelope(&[1, 0, 0]), Err(EnvelopeError::Short(3)));
        assert_eq!(open_envelope(&[]), Err(EnvelopeError::Short(0)));
        assert_eq!(
            open_envelope(&[9, 0, 0, 0, 0]),
            Err(EnvelopeError::UnknownTag(9))
        );
        assert_eq!(sender_of_key(&link_key("r1", "b", "a")), Some("b"));
        let mut batch = Vec::new();
        for e in [&b"one"[..], b"", b"three"] {
            frame(&mut batch, e);
        }
        let got: Vec<_> = frames(&batch).collect();
        assert_eq!(got, [Ok(&b"one"[..]), Ok(&b""[..]), Ok(&b"three"[..])]);
        let cut: Vec<_> = frames(&batch[..batch.len() - 2]).collect();
        assert_eq!(cut.last(), Some(&Err(EnvelopeError::Short(3))));
        assert_eq!(
            frames(&[1, 0]).collect::<Vec<_>>(),
            [Err(EnvelopeError::Short(2))]
        );
        assert_eq!(inbox_key("r1", "a"), "bess/r1/link/*/a");
    }

    #[test]
    fn every_sample_a_remote_reader_needs_is_routed_once_and_none_loops_back() {
        // Three hosts: plant alone on a, {1, 3} on b, {2, 4} on c.
        let v = default();
        let text = r#"
            [[hosts]]
            name = "a"
            endpoint = "tcp/10.213.1.1:7447"
            plant = true
            [[hosts]]
            name = "b"
            endpoint = "tcp/10.213.1.2:7447"
            agents = [1, 3]
            [[hosts]]
            name = "c"
            endpoint = "tcp/10.213.2.2:7447"
            agents = [2, 4]
        "#;
        let p = bess_config::placement(text, "three.toml", &v).expect("valid");
        for i in 0..v.len() {
            let id = v.ids[i];
            let home = p.host_of(id).expect("placed");
            // Its measurement comes from the plant's host, once.
            let measured: Vec<usize> = (0..3)
                .filter(|&from| {
                    routes(&v, &p, from, home)
                        .iter()
                        .any(|r| r.channel == Channel::Measurement(id))
                })
                .collect();
            assert_eq!(measured, [p.plant], "battery {id}");
            // Its neighbours' edge messages reach it from their hosts, exactly.
            for &j in v.graph.neighbours(i) {
                let peer = v.ids[j];
                let there = p.host_of(peer).expect("placed");
                let carried = routes(&v, &p, there, home)
                    .iter()
                    .any(|r| r.channel == Channel::Edge(peer) && r.senders == [peer]);
                assert_eq!(carried, there != home, "edge {peer} → {id}");
            }
        }
        // No route carries a sender of the host it goes to.
        for from in 0..3 {
            for to in 0..3 {
                for r in routes(&v, &p, from, to) {
                    for s in &r.senders {
                        assert_eq!(origin(&p, *s), Some(from), "{r:?} from {from} to {to}");
                    }
                }
            }
        }
    }
}
