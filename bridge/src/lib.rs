//! bess-bridge: what a run spread over hosts sends between them, free of I/O.
//!
//! Inside a host every process shares iceoryx2; across hosts one bridge per host
//! carries samples (issue 12: over zenoh, in `process/`, not built yet). Which
//! samples is decided here, from the scenario and its [`Placement`]: a sample goes
//! from host X to host Y when it is published on X and something on Y reads it.
//! Publishers: the plant publishes measurements; each agent its setpoints, its
//! edge messages, its events and its telemetry. Readers: each agent its own
//! measurement and its neighbours' edge messages; the plant the setpoints; the
//! recorder (on the plant's host) everything. A bridge forwards only samples whose
//! header sender is one of its own host's (so what it publishes for a remote
//! sender never goes back), and wakes the reader after the sample is in
//! ([`Route::wake`]). The plant's ticks, supervision and the recorder's channels
//! stay on the plant's host.

#![forbid(unsafe_code)]

use bess_bus::{Channel, Wake, PLANT_ID};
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
    out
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
            ]
        );
        assert!(routes(&v, &p, 1, 1).is_empty());
        assert!(routes(&v, &p, 0, 7).is_empty());
        let wakes: Vec<_> = routes(&v, &p, 0, 1).iter().map(|r| r.wake).collect();
        assert_eq!(wakes, [Some(Wake::Agent(3)), Some(Wake::Agent(4)), None]);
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
                        let origin = if *s == PLANT_ID {
                            Some(p.plant)
                        } else {
                            p.host_of(*s)
                        };
                        assert_eq!(origin, Some(from), "{r:?} from {from} to {to}");
                    }
                }
            }
        }
    }
}
