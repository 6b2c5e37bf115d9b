//! The plant's side of supervision. The launcher is the parent of every agent
//! process, so it alone sees how one ended (signal or exit code); it tells the
//! plant on `bess/supervision`. The plant decides the tick: a crashed agent's
//! battery departs (its bus and links drop, as for `isolate`) at the next tick it
//! starts, and a respawned agent's battery rejoins at the first tick after the new
//! process announced itself, through the same funnel-restart handshake as a
//! scenario `restart`. Each departure and rejoin is published with its tick, so a
//! replay applies exactly what the plant applied.

use super::agents::Agents;
use super::ports::Ports;
use anyhow::{anyhow, Result};
use bess_bus::{self as ipc, Header, SupervisionKind, SupervisionMsg, PLANT_ID};
use bess_config::ValidScenario;
use bess_plant::{Plant, TopologyChange};

pub(super) struct Supervised {
    /// One per battery.
    rows: Vec<Departure>,
    seq: u64,
}

/// One battery's standing with the launcher.
#[derive(Clone, Copy, Default)]
struct Departure {
    /// Departed after a crash and not yet back.
    out: bool,
    /// The launcher said a new process is starting for the battery.
    coming: bool,
    crashed_pid: Option<u32>,
}

impl Supervised {
    pub fn new(n: usize) -> Supervised {
        Supervised {
            rows: vec![Departure::default(); n],
            seq: 0,
        }
    }

    /// A scenario `restart` of `battery`: the launcher starts the new process.
    pub fn request_restart(&mut self, ports: &Ports, battery: u32, at: (u64, f64)) -> Result<()> {
        let about = SupervisionMsg {
            battery,
            ..Default::default()
        };
        self.publish(ports, SupervisionKind::RestartRequested, about, at)
    }

    /// A `kill` (or a silent agent) of `battery`, whose agent runs on another
    /// host: that host's launcher SIGKILLs it.
    pub fn request_kill(&mut self, ports: &Ports, battery: u32, at: (u64, f64)) -> Result<()> {
        let about = SupervisionMsg {
            battery,
            ..Default::default()
        };
        self.publish(ports, SupervisionKind::KillRequested, about, at)
    }

    /// Departed batteries whose new process the launcher has started.
    pub fn coming(&self) -> Vec<usize> {
        (0..self.rows.len())
            .filter(|&i| self.rows[i].out && self.rows[i].coming)
            .collect()
    }

    /// Drains the launcher's notices and applies crashes at tick `k`.
    pub fn take_notices(
        &mut self,
        ports: &Ports,
        v: &ValidScenario,
        agents: &mut Agents,
        plant: &mut Plant,
        (k, t): (u64, f64),
        changes: &mut Vec<TopologyChange>,
    ) -> Result<()> {
        while let Some(s) = ports
            .supervision_in
            .receive()
            .map_err(|e| anyhow!("receive: {e:?}"))?
        {
            let m = *s.payload();
            let Some(i) = v.index_of(m.battery) else {
                continue;
            };
            if !ipc::is_supervisor(m.header.sender) {
                continue; // our own departures and rejoins
            }
            // The process that is gone: the one named, or, when a bridge tells that
            // the agent's host was lost (no pid), whichever announced itself last.
            let agent = &mut agents[i];
            let gone = match m.header.sender {
                ipc::BRIDGE_ID => agent.process.pid,
                _ => Some(m.pid),
            };
            let row = &mut self.rows[i];
            match SupervisionKind::try_from(m.kind) {
                Ok(SupervisionKind::Crashed) if !row.out => {
                    // The crashed process, not a newcomer that already announced itself.
                    if agent.process.pid.is_none_or(|p| Some(p) == gone) {
                        agent.forget();
                    }
                    plant.supervised_departure(i, changes);
                    row.out = true;
                    row.crashed_pid = gone;
                    eprintln!(
                        "bess-plant: agent {} crashed ({}); battery departs at tick {k}",
                        m.battery,
                        m.how()
                    );
                    self.publish(ports, SupervisionKind::Departed, m, (k, t))?;
                }
                // A newcomer that died before it announced itself: no longer coming
                // (until the launcher says it started another).
                Ok(SupervisionKind::Crashed) => {
                    row.coming = false;
                    row.crashed_pid = gone;
                }
                Ok(SupervisionKind::Respawned) => row.coming = true,
                Ok(SupervisionKind::GivenUp) => row.coming = false,
                _ => {}
            }
        }
        Ok(())
    }

    /// Brings back every departed battery whose new agent has announced itself.
    pub fn rejoin_ready(
        &mut self,
        ports: &Ports,
        v: &ValidScenario,
        agents: &Agents,
        plant: &mut Plant,
        (k, t): (u64, f64),
        changes: &mut Vec<TopologyChange>,
    ) -> Result<()> {
        for i in 0..self.rows.len() {
            if !self.rows[i].out {
                continue;
            }
            // The timeline killed the battery while it was out: it stays out (the
            // plant's kill check stops the newcomer).
            let agent = &agents[i].process;
            let fresh = agent.ready
                && agent.pid.is_some()
                && agent.pid != self.rows[i].crashed_pid
                && !plant.timeline_state(i).0;
            if fresh {
                plant.supervised_rejoin(i, changes);
                self.rows[i].out = false;
                self.rows[i].coming = false;
                let m = SupervisionMsg {
                    battery: v.ids[i],
                    pid: agent.pid.unwrap_or(0),
                    ..Default::default()
                };
                self.publish(ports, SupervisionKind::Rejoined, m, (k, t))?;
            }
        }
        Ok(())
    }

    fn publish(
        &mut self,
        ports: &Ports,
        kind: SupervisionKind,
        about: SupervisionMsg,
        (k, t): (u64, f64),
    ) -> Result<()> {
        self.seq += 1;
        ipc::send(
            &ports.supervision_out,
            SupervisionMsg {
                header: Header {
                    sender: PLANT_ID,
                    seq: self.seq,
                    tick: k,
                    sim_time: t,
                    send_stamp_ns: bess_run::monotonic_ns(),
                    ..Default::default()
                },
                kind: kind as u8,
                ..about
            },
        )
    }
}
