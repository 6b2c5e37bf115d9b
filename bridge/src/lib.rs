//! bess-bridge: what a run spread over hosts sends between them, free of I/O.
//!
//! Inside a host every process shares iceoryx2; across hosts one bridge per host
//! carries samples (over zenoh: the `bess-bridge` binary in `process/`). Which
//! samples is decided here, from the scenario and its [`Placement`]: a sample goes
//! from host X to host Y when it is published on X and something on Y reads it.
//! Publishers: the plant publishes measurements; each agent its setpoints, its
//! edge messages, its events and its telemetry. Readers: each agent its own
//! measurement and its neighbours' edge messages; the plant the setpoints; the
//! recorder (on the plant's host) everything. A bridge forwards only samples whose
//! header sender is one of its own host's (so what it publishes for a remote
//! sender never goes back), and wakes the reader after the sample is in
//! ([`Route::wake`]). Supervision crosses too: the plant's requests (kill or
//! start a battery's agent) go to every agent host, whose launcher
//! ([`bess_bus::host_launcher_id`]) answers with its crash, respawn and give-up
//! notices. The plant's ticks and the recorder's channels stay on the plant's
//! host.

#![forbid(unsafe_code)]

use bess_bus::{host_launcher_id, Channel, Wake, PLANT_ID};
use bess_config::{Placement, ValidScenario};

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
/// order; empty for a host to itself.
pub fn routes(v: &ValidScenario, p: &Placement, from: usize, to: usize) -> Vec<Route> {
    if from == to || from >= p.hosts.len() || to >= p.hosts.len() {
        return Vec::new();
    }
    let on = |host: usize| -> Vec<u32> {
        let mut ids: Vec<u32> = v
            .ids
            .iter()
            .copied()
            .filter(|&id| p.host_of(id) == Some(host))
            .collect();
        ids.sort_unstable();
        ids
    };
    let (senders, readers) = (on(from), on(to));
    let mut out = Vec::new();
    if from == p.plant {
        for &id in &readers {
            out.push(Route {
                channel: Channel::Measurement(id),
                senders: vec![PLANT_ID],
                wake: Some(Wake::Agent(id)),
            });
        }
    }
    if to == p.plant && !senders.is_empty() {
        out.push(Route {
            channel: Channel::Setpoint,
            senders: senders.clone(),
            wake: Some(Wake::Plant),
        });
    }
    for &id in &senders {
        let neighbour_there = v.index_of(id).is_some_and(|i| {
            v.graph
                .neighbours(i)
                .iter()
                .any(|&j| readers.contains(&v.ids[j]))
        });
        if neighbour_there || to == p.plant {
            out.push(Route {
                channel: Channel::Edge(id),
                senders: vec![id],
                wake: None,
            });
        }
    }
    if to == p.plant && !senders.is_empty() {
        for channel in [Channel::AgentEvent, Channel::Telemetry] {
            out.push(Route {
                channel,
                senders: senders.clone(),
                wake: None,
            });
        }
    }
    // The plant's requests to each host's launcher, and its notices back.
    let supervisor = if from == p.plant {
        PLANT_ID
    } else {
        host_launcher_id(from)
    };
    if from == p.plant || to == p.plant {
        out.push(Route {
            channel: Channel::Supervision,
            senders: vec![supervisor],
            wake: None,
        });
    }
    out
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

/// The sending host's name in a [`link_key`].
pub fn sender_of_key(key: &str) -> Option<&str> {
    let mut parts = key.rsplitn(3, '/');
    let _to = parts.next()?;
    parts.next()
}

/// The channels a bridge carries and their tag on the wire.
const TAGS: [(u8, &str); 6] = [
    (1, "measurement"),
    (2, "setpoint"),
    (3, "edge"),
    (4, "agent_event"),
    (5, "telemetry"),
    (6, "supervision"),
];

fn tag_of(c: Channel) -> Option<u8> {
    let name = match c {
        Channel::Measurement(_) => "measurement",
        Channel::Setpoint => "setpoint",
        Channel::Edge(_) => "edge",
        Channel::AgentEvent => "agent_event",
        Channel::Telemetry => "telemetry",
        Channel::Supervision => "supervision",
        _ => return None,
    };
    TAGS.iter().find(|(_, n)| *n == name).map(|(t, _)| *t)
}

/// A sample on the wire between bridges: the channel's tag (u8), its id (u32 LE;
/// 0 for a fixed channel), the sample's CDR encoding (the log's own, so the
/// header with its sequence number crosses unchanged).
pub fn envelope(c: Channel, cdr: &[u8]) -> Option<Vec<u8>> {
    let id = match c {
        Channel::Measurement(id) | Channel::Edge(id) => id,
        _ => 0,
    };
    let mut out = Vec::with_capacity(5 + cdr.len());
    out.push(tag_of(c)?);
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
    let c = match TAGS.iter().find(|(t, _)| *t == tag).map(|(_, n)| *n) {
        Some("measurement") => Channel::Measurement(id),
        Some("setpoint") => Channel::Setpoint,
        Some("edge") => Channel::Edge(id),
        Some("agent_event") => Channel::AgentEvent,
        Some("telemetry") => Channel::Telemetry,
        Some("supervision") => Channel::Supervision,
        _ => return Err(EnvelopeError::UnknownTag(tag)),
    };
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
