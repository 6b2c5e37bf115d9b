//! Placement as data: which host runs the plant (with the recorder and the
//! launcher) and which runs each battery's agent, and where each host's bridge
//! listens for the others — a hosts file (TOML, `config/hosts/`), checked
//! against the scenario it places. Free of I/O.
//!
//! ```toml
//! [[hosts]]
//! name = "a"
//! endpoint = "tcp/10.213.1.1:7447"
//! plant = true
//! agents = [1, 2]
//!
//! [[hosts]]
//! name = "b"
//! endpoint = "tcp/10.213.1.2:7447"
//! agents = [3, 4]
//! ```
//!
//! Only TCP endpoints on one named address are taken: a bridge never listens on
//! every interface (0.0.0.0 or ::), and its port is fixed so the other hosts
//! can reach it.

use crate::{ConfigError, Problem, ValidScenario};

/// The most hosts a hosts file may place a run on.
pub const MAX_HOSTS: usize = 256;
use serde::Deserialize;
use std::net::SocketAddr;

/// A hosts file as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HostsFile {
    pub hosts: Vec<HostSpec>,
}

/// One host of a hosts file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// What `bess-hil host NAME` is given on that machine.
    pub name: String,
    /// Where this host's bridge listens, `tcp/ADDRESS:PORT`.
    pub endpoint: String,
    /// Runs the plant, the recorder and the launcher (exactly one host).
    #[serde(default)]
    pub plant: bool,
    /// The batteries whose agents run here.
    #[serde(default)]
    pub agents: Vec<u32>,
}

/// A checked placement of one scenario's processes.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    pub hosts: Vec<PlacedHost>,
    /// Index into `hosts` of the plant's host.
    pub plant: usize,
}

/// One host of a checked placement.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedHost {
    pub name: String,
    pub endpoint: SocketAddr,
    pub agents: Vec<u32>,
}

impl Placement {
    /// The host (index) that runs battery `id`'s agent.
    pub fn host_of(&self, id: u32) -> Option<usize> {
        self.hosts.iter().position(|h| h.agents.contains(&id))
    }

    /// The host (index) named `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.hosts.iter().position(|h| h.name == name)
    }
}

/// The address of a `tcp/ADDRESS:PORT` endpoint, or why it is refused.
pub fn tcp_endpoint(endpoint: &str) -> Result<SocketAddr, String> {
    let Some(addr) = endpoint.strip_prefix("tcp/") else {
        return Err("only TCP endpoints are supported: write tcp/ADDRESS:PORT".into());
    };
    let addr: SocketAddr = addr
        .parse()
        .map_err(|e| format!("not ADDRESS:PORT ({e}), e.g. tcp/192.168.1.10:7447"))?;
    if addr.ip().is_unspecified() {
        return Err(format!(
            "{} listens on every interface; name the address the other hosts reach this one at",
            addr.ip()
        ));
    }
    if addr.port() == 0 {
        return Err("port 0 is any free port, which the other hosts cannot know".into());
    }
    Ok(addr)
}

/// Parses and checks hosts file text against the scenario it places; `file` is
/// only used in error messages.
pub fn placement(text: &str, file: &str, v: &ValidScenario) -> Result<Placement, ConfigError> {
    let parsed: HostsFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: file.to_string(),
        message: e.to_string(),
    })?;
    check(parsed, file, v)
}

fn check(f: HostsFile, file: &str, v: &ValidScenario) -> Result<Placement, ConfigError> {
    let mut problems = Vec::new();
    let mut problem = |field: String, value: String, reason: String| {
        problems.push(Problem {
            field,
            value,
            reason,
        })
    };
    if f.hosts.is_empty() {
        problem("hosts".into(), "[]".into(), "no host is named".into());
    }
    let mut hosts = Vec::new();
    // Battery id → the host it was placed on first.
    let mut placed: std::collections::BTreeMap<u32, usize> = Default::default();
    for (i, h) in f.hosts.iter().enumerate() {
        let at = |field: &str| format!("hosts[{i}].{field}");
        let valid_name = !h.name.is_empty()
            && h.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid_name {
            problem(
                at("name"),
                format!("{:?}", h.name),
                "a host name is letters, digits, '-' and '_'".into(),
            );
        } else if f.hosts[..i].iter().any(|o| o.name == h.name) {
            problem(
                at("name"),
                format!("{:?}", h.name),
                "another host has this name".into(),
            );
        }
        let endpoint = match tcp_endpoint(&h.endpoint) {
            Ok(a) => {
                if f.hosts[..i]
                    .iter()
                    .any(|o| tcp_endpoint(&o.endpoint).ok() == Some(a))
                {
                    problem(
                        at("endpoint"),
                        format!("{:?}", h.endpoint),
                        "another host listens there".into(),
                    );
                }
                Some(a)
            }
            Err(why) => {
                problem(at("endpoint"), format!("{:?}", h.endpoint), why);
                None
            }
        };
        for (k, &id) in h.agents.iter().enumerate() {
            let field = format!("hosts[{i}].agents[{k}]");
            if v.index_of(id).is_none() {
                problem(
                    field,
                    id.to_string(),
                    format!("the scenario has no battery {id} (its ids: {:?})", v.ids),
                );
            } else if let Some(&o) = placed.get(&id) {
                problem(
                    field,
                    id.to_string(),
                    format!("battery {id} is already placed on {:?}", f.hosts[o].name),
                );
            } else {
                placed.insert(id, i);
            }
        }
        if let Some(endpoint) = endpoint {
            hosts.push(PlacedHost {
                name: h.name.clone(),
                endpoint,
                agents: h.agents.clone(),
            });
        }
    }
    if f.hosts.len() > MAX_HOSTS {
        problem(
            "hosts".into(),
            format!("{} hosts", f.hosts.len()),
            format!("at most {MAX_HOSTS} (each host's launcher has its own sender id)"),
        );
    }
    let plants: Vec<usize> = (0..f.hosts.len()).filter(|&i| f.hosts[i].plant).collect();
    if plants.len() != 1 {
        problem(
            "hosts[].plant".into(),
            format!("{} hosts", plants.len()),
            "exactly one host runs the plant (plant = true)".into(),
        );
    }
    let unplaced: Vec<u32> = v
        .ids
        .iter()
        .copied()
        .filter(|&id| !f.hosts.iter().any(|h| h.agents.contains(&id)))
        .collect();
    if !unplaced.is_empty() {
        problem(
            "hosts[].agents".into(),
            format!("{unplaced:?}"),
            "these batteries' agents run on no host".into(),
        );
    }
    if !problems.is_empty() {
        return Err(ConfigError::Invalid {
            file: file.to_string(),
            problems,
        });
    }
    Ok(Placement {
        hosts,
        plant: plants[0],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default() -> ValidScenario {
        crate::from_str(include_str!("../scenarios/default.toml"), "default.toml").expect("valid")
    }

    const TWO: &str = r#"
        [[hosts]]
        name = "a"
        endpoint = "tcp/10.213.1.1:7447"
        plant = true
        agents = [1, 2]

        [[hosts]]
        name = "b"
        endpoint = "tcp/10.213.1.2:7447"
        agents = [3, 4]
    "#;

    #[test]
    fn a_placement_names_every_agent_and_one_plant() {
        let p = placement(TWO, "two.toml", &default()).expect("valid");
        assert_eq!(p.plant, 0);
        assert_eq!(p.host_of(3), Some(1));
        assert_eq!(p.index_of("b"), Some(1));
        assert_eq!(
            p.hosts[1].endpoint,
            "10.213.1.2:7447".parse().expect("addr")
        );
        // The shipped example is valid for the scenario it splits.
        let shipped = include_str!("../hosts/default-two-hosts.toml");
        placement(shipped, "default-two-hosts.toml", &default()).expect("shipped is valid");
    }

    #[test]
    fn more_hosts_than_sender_ids_are_refused() {
        let mut text = String::from(
            "[[hosts]]\nname = \"a\"\nendpoint = \"tcp/10.0.0.1:7447\"\nplant = true\nagents = [1, 2, 3, 4]\n",
        );
        for i in 1..=MAX_HOSTS {
            text += &format!(
                "[[hosts]]\nname = \"h{i}\"\nendpoint = \"tcp/10.{}.{}.2:7447\"\n",
                i / 256,
                i % 256
            );
        }
        let p = problems(&text);
        assert!(
            p.iter()
                .any(|p| p.field == "hosts" && p.value == format!("{} hosts", MAX_HOSTS + 1)),
            "{p:?}"
        );
        // At the limit it is fine.
        let at_limit: String = text
            .split("[[hosts]]")
            .take(MAX_HOSTS + 1)
            .collect::<Vec<_>>()
            .join("[[hosts]]");
        placement(&at_limit, "limit.toml", &default()).expect("MAX_HOSTS hosts are fine");
    }

    fn problems(text: &str) -> Vec<Problem> {
        match placement(text, "bad.toml", &default()) {
            Err(e) => e.problems().to_vec(),
            Ok(p) => panic!("accepted: {p:?}"),
        }
    }

    #[test]
    fn every_mistake_is_named_by_field_value_and_reason() {
        let bad = r#"
            [[hosts]]
            name = "a"
            endpoint = "tcp/0.0.0.0:7447"
            agents = [1, 9]

            [[hosts]]
            name = "a"
            endpoint = "udp/10.0.0.2:7447"
            agents = [1]
        "#;
        let p = problems(bad);
        let fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "hosts[0].endpoint",
                "hosts[0].agents[1]",
                "hosts[1].name",
                "hosts[1].endpoint",
                "hosts[1].agents[0]",
                "hosts[].plant",
                "hosts[].agents",
            ],
            "{p:#?}"
        );
        assert!(p[0].reason.contains("every interface"), "{}", p[0]);
        assert!(p[1].reason.contains("no battery 9"), "{}", p[1]);
        assert!(p[4].reason.contains("already placed on \"a\""), "{}", p[4]);
        assert_eq!(p[6].value, "[2, 3, 4]");
        // Port 0, a name with a space, a typo'd field.
        assert!(tcp_endpoint("tcp/10.0.0.1:0").is_err());
        assert!(tcp_endpoint("tcp/10.0.0.1").is_err());
        assert!(tcp_endpoint("tcp/[::1]:7447").is_ok());
        let spaced = TWO.replace("name = \"b\"", "name = \"b c\"");
        assert_eq!(problems(&spaced)[0].field, "hosts[1].name");
        let typo = TWO.replace("agents = [3, 4]", "agent = [3, 4]");
        assert!(matches!(
            placement(&typo, "typo.toml", &default()),
            Err(ConfigError::Parse { .. })
        ));
    }
}
