//! The launcher's watch over its agent processes, on every host that runs agents:
//! an unplanned exit is told to the plant on `bess/supervision` and answered, by
//! [`super::supervisor`]'s pure restart policy, with a new process after its
//! backoff or with giving the battery up; the plant's requests (a scenario
//! `restart` or `kill`, or a silent agent) are carried out here.

use super::processes::Proc;
use super::{agents::AgentLaunch, supervisor};
use anyhow::{anyhow, Context, Result};
use bess_bus::{Channel, SupervisionKind, SupervisionMsg, PLANT_ID};
use bess_config::ValidScenario;
use bess_run::exit;
use bess_run::process::sys;
use std::process::Command;
use std::time::{Duration, Instant};

/// An agent exits 0 when the plant ends the run; the plant exits soon after. One
/// that exited 0 this long before the plant left on its own (an unplanned exit).
const CLEAN_EXIT_GRACE: Duration = Duration::from_secs(5);

/// The launcher's watch over the agent processes: an unplanned exit is told to the
/// plant and, by the restart budget, answered with a new process after the backoff.
pub(super) struct AgentSupervisor {
    pub(super) budget: supervisor::RestartBudget,
    respawn_at: Vec<Option<Instant>>,
    /// When an agent exited 0 while the plant still ran.
    clean_exit: Vec<Option<Instant>>,
    pub(super) failures: Vec<String>,
    pub(super) notices: iceoryx2::port::publisher::Publisher<bess_bus::Ipc, SupervisionMsg, ()>,
    /// The plant's requests: a scenario `restart` wants a new process.
    pub(super) requests: iceoryx2::port::subscriber::Subscriber<bess_bus::Ipc, SupervisionMsg, ()>,
    /// CPU seconds of each battery's agent processes that are gone.
    pub(super) retired_cpu: Vec<f64>,
    seq: u64,
    /// Batteries the timeline kills: their SIGKILL is planned, not a crash.
    planned_kills: Vec<u32>,
    ids: Vec<u32>,
    /// Per battery: what runs its agent (the process's name and whose exit codes).
    launches: Vec<AgentLaunch>,
    /// Per battery: its agent runs on another host (not ours to restart).
    pub(super) remote: Vec<bool>,
    /// The header sender of its notices: [`bess_bus::LAUNCHER_ID`] on the plant's
    /// host, [`bess_bus::host_launcher_id`] on another.
    sender: u32,
}

/// A launcher's port on `bess/supervision`: its notices out, the plant's
/// requests in.
pub(super) type SupervisionPorts = (
    iceoryx2::port::publisher::Publisher<bess_bus::Ipc, SupervisionMsg, ()>,
    iceoryx2::port::subscriber::Subscriber<bess_bus::Ipc, SupervisionMsg, ()>,
);

/// A launcher's node and its port on `bess/supervision` (every host's launcher).
pub(super) fn launcher_ports(
    ns: &bess_bus::Namespace,
) -> Result<(iceoryx2::node::Node<bess_bus::Ipc>, SupervisionPorts)> {
    let node = ns.node("bess_launcher")?;
    let notices = ns.publisher(&node, Channel::Supervision)?;
    let requests = ns.subscriber(&node, Channel::Supervision)?;
    Ok((node, (notices, requests)))
}

impl AgentSupervisor {
    /// Watches the agents of `v` not `remote` here, telling the plant as `sender`.
    pub(super) fn new(
        v: &ValidScenario,
        config: bess_config::SupervisionConfig,
        (notices, requests): SupervisionPorts,
        remote: Vec<bool>,
        sender: u32,
        launches: Vec<AgentLaunch>,
    ) -> AgentSupervisor {
        AgentSupervisor {
            budget: supervisor::RestartBudget::new(config, v.len()),
            respawn_at: vec![None; v.len()],
            clean_exit: vec![None; v.len()],
            failures: Vec::new(),
            notices,
            requests,
            retired_cpu: vec![0.0; v.len()],
            seq: 0,
            // Agents the timeline kills: their SIGKILL is planned, not a failure.
            planned_kills: v
                .scenario
                .events
                .iter()
                .filter(|e| e.action == bess_config::EventAction::Kill)
                .filter_map(|e| e.battery)
                .collect(),
            ids: v.ids.clone(),
            launches,
            remote,
            sender,
        }
    }

    fn notify(
        &mut self,
        kind: bess_bus::SupervisionKind,
        i: usize,
        pid: u32,
        status: Option<std::process::ExitStatus>,
    ) -> Result<()> {
        use std::os::unix::process::ExitStatusExt;
        self.seq += 1;
        bess_bus::send(
            &self.notices,
            bess_bus::SupervisionMsg {
                header: bess_bus::Header {
                    sender: self.sender,
                    seq: self.seq,
                    send_stamp_ns: bess_run::monotonic_ns(),
                    ..Default::default()
                },
                battery: self.ids[i],
                pid,
                kind: kind as u8,
                exit_code: status.and_then(|s| s.code()).unwrap_or(0) as u32,
                signal: status.and_then(|s| s.signal()).unwrap_or(0) as u32,
                ..Default::default()
            },
        )
    }

    /// Battery `i`'s agent slot at `now`: notice an exit, start a due respawn.
    pub(super) fn watch(
        &mut self,
        i: usize,
        slot: &mut Option<Proc>,
        now: Instant,
        spawn: &dyn Fn(usize) -> Command,
    ) -> Result<()> {
        use bess_bus::SupervisionKind as Kind;
        use std::os::unix::process::ExitStatusExt;
        let id = self.ids[i];
        if let (Some(p), None) = (slot.as_ref(), self.respawn_at[i]) {
            if let Some(status) = p.status {
                let planned =
                    self.planned_kills.contains(&id) && status.signal() == Some(sys::SIGKILL);
                if planned {
                    self.retired_cpu[i] += p.cpu_s;
                    *slot = None;
                    return Ok(());
                }
                // Exit 0 means the plant ended the run, and the plant exits right
                // after; an agent that left with 0 while the plant still runs well
                // after that left on its own.
                if status.success() {
                    let since = *self.clean_exit[i].get_or_insert(now);
                    if now.duration_since(since) < CLEAN_EXIT_GRACE {
                        return Ok(());
                    }
                }
                self.clean_exit[i] = None;
                let pid = p.child.id();
                let text = format!("{} (pid {pid}) {}", p.name, p.ended());
                eprintln!("bess-hil: {text} before the run ended");
                self.failures.push(text);
                self.notify(Kind::Crashed, i, pid, Some(status))?;
                // Stopped on request (SIGTERM/SIGINT, exit code 5) is a clean exit.
                let failed =
                    !status.success() && status.code() != Some(i32::from(exit::TERMINATED));
                match self.budget.decide(i, failed, now) {
                    supervisor::Decision::Restart { at } => self.respawn_at[i] = Some(at),
                    supervisor::Decision::GiveUp(why) => {
                        eprintln!("bess-hil: battery {id} stays without an agent ({why})");
                        self.notify(Kind::GivenUp, i, pid, Some(status))?;
                        self.retired_cpu[i] += p.cpu_s;
                        *slot = None;
                    }
                }
            }
        }
        if self.respawn_at[i].is_some_and(|at| now >= at) {
            self.respawn_at[i] = None;
            let child = spawn(i)
                .spawn()
                .with_context(|| format!("restarting {}", self.launches[i].process_name()))?;
            self.notify(Kind::Respawned, i, child.id(), None)?;
            if let Some(old) = slot.take() {
                self.retired_cpu[i] += old.cpu_s;
            }
            *slot = Some(Proc::agent(&self.launches[i], child));
        }
        Ok(())
    }

    /// Does what the plant asked for: starts a process (scenario `restart`
    /// events) with the same command line as the first start, or SIGKILLs one
    /// (a `kill`, or a silent agent, on a host where the plant cannot signal).
    /// Requests about agents on other hosts are their launcher's.
    pub(super) fn serve_requests(
        &mut self,
        agents: &mut [Option<Proc>],
        spawn: &dyn Fn(usize) -> Command,
    ) -> Result<()> {
        while let Some(s) = self
            .requests
            .receive()
            .map_err(|e| anyhow!("receive: {e:?}"))?
        {
            let m = *s.payload();
            let kind = SupervisionKind::try_from(m.kind);
            let asked = m.header.sender == PLANT_ID
                && matches!(
                    kind,
                    Ok(SupervisionKind::RestartRequested | SupervisionKind::KillRequested)
                );
            let Some(i) = self
                .ids
                .iter()
                .position(|&id| id == m.battery)
                .filter(|&i| asked && !self.remote[i])
            else {
                continue;
            };
            if kind == Ok(SupervisionKind::KillRequested) {
                // The exit is then noticed by `watch` as any other (planned when
                // the timeline kills the battery).
                if let Some(p) = agents[i].as_ref().filter(|p| p.status.is_none()) {
                    p.signal(sys::SIGKILL);
                }
                continue;
            }
            let child = spawn(i)
                .spawn()
                .with_context(|| format!("restarting {}", self.launches[i].process_name()))?;
            if let Some(old) = agents[i].take() {
                self.retired_cpu[i] += old.cpu_s;
            }
            agents[i] = Some(Proc::agent(&self.launches[i], child));
        }
        Ok(())
    }
}
