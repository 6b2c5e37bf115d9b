//! The plant's bookkeeping of the agent processes, one [`AgentRow`] per battery:
//! its ports, latest setpoint, pid (for `kill` events), readiness, liveness, late
//! setpoints.

use super::ports::{AgentPorts, Ports};
use anyhow::{anyhow, Result};
use bess_bus::SetpointMsg;
use bess_config::ValidScenario;
use bess_run::process::{controls::InForce, sys};
use bess_run::{exit, fail};
use std::ops::{Index, IndexMut};
use std::time::{Duration, Instant};

/// Per-agent bookkeeping of the plant: one row per battery, in the scenario's order.
pub(super) struct Agents {
    rows: Vec<AgentRow>,
    pub deaths: Vec<String>,
    /// The run's id: a pid is signalled only if its command line names it.
    pub run_id: String,
}

/// One battery's agent, as the plant sees it.
pub(super) struct AgentRow {
    pub ports: AgentPorts,
    /// The sequence of its measurement service (one per agent, so readers can
    /// count gaps).
    pub seq: u64,
    /// When its measurement of the tick was sent (for the chain latency).
    pub sent_ns: u64,
    pub latest: Option<SetpointMsg>,
    /// When the plant received `latest` (CLOCK_MONOTONIC ns).
    pub received_ns: u64,
    /// Its setpoints that missed their tick (realtime).
    pub late: u64,
    pub process: AgentProcess,
}

/// What the plant knows of one agent's process.
#[derive(Default)]
pub(super) struct AgentProcess {
    pub pid: Option<u32>,
    pub controls: InForce,
    pub ready: bool,
    pub last_heard: Option<Instant>,
    /// Its agent runs on another host (its pid is not ours to signal).
    pub remote: bool,
}

impl Agents {
    /// One row per battery of `v`, with its ports; none has announced itself yet.
    pub fn new(
        v: &ValidScenario,
        ports: Vec<AgentPorts>,
        remote_agents: &[u32],
        run_id: &str,
    ) -> Agents {
        let rows = v
            .ids
            .iter()
            .zip(ports)
            .map(|(id, ports)| AgentRow {
                ports,
                seq: 0,
                sent_ns: 0,
                latest: None,
                received_ns: 0,
                late: 0,
                process: AgentProcess {
                    remote: remote_agents.contains(id),
                    ..Default::default()
                },
            })
            .collect();
        Agents {
            rows,
            deaths: Vec::new(),
            run_id: run_id.to_string(),
        }
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn iter(&self) -> impl Iterator<Item = &AgentRow> {
        self.rows.iter()
    }

    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut AgentRow> {
        self.rows.iter_mut()
    }

    /// Drains the setpoint service: ready announcements and setpoints.
    pub fn collect(&mut self, ports: &Ports, v: &ValidScenario) -> Result<()> {
        while let Some(s) = ports
            .setpoints
            .receive()
            .map_err(|e| anyhow!("receive: {e:?}"))?
        {
            let p = *s.payload();
            let Some(i) = v.index_of(p.header.sender) else {
                continue;
            };
            let row = &mut self.rows[i];
            row.process.last_heard = Some(Instant::now());
            if p.ready != 0 {
                row.process.ready = true;
                row.process.pid = Some(p.pid).filter(|&p| p > 1);
                row.process.controls = InForce {
                    requested: p.controls_requested,
                    granted: p.controls_granted,
                };
            } else {
                row.latest = Some(p);
                row.received_ns = bess_run::monotonic_ns();
            }
        }
        Ok(())
    }

    /// Waits until every agent in `which` announced itself. At the start of the run
    /// (`at_start`) an agent process the launcher saw exit ends the wait at once:
    /// the run cannot start without it.
    pub fn await_ready(
        &mut self,
        ports: &Ports,
        v: &ValidScenario,
        which: &[usize],
        timeout: Duration,
        at_start: bool,
    ) -> Result<()> {
        let started = Instant::now();
        loop {
            self.collect(ports, v)?;
            while let Some(s) = at_start
                .then(|| ports.supervision_in.receive())
                .transpose()
                .map_err(|e| anyhow!("receive: {e:?}"))?
                .flatten()
            {
                let m = *s.payload();
                let crashed = bess_bus::is_supervisor(m.header.sender)
                    && bess_bus::SupervisionKind::try_from(m.kind)
                        == Ok(bess_bus::SupervisionKind::Crashed);
                if crashed
                    && v.index_of(m.battery)
                        .is_some_and(|i| !self[i].process.ready)
                {
                    return Err(fail(
                        exit::AGENT_LOST,
                        format!(
                            "agent {} exited ({}) before it announced itself; the run cannot start",
                            m.battery,
                            m.how()
                        ),
                    ));
                }
            }
            let missing: Vec<u32> = which
                .iter()
                .filter(|&&i| !self[i].process.ready)
                .map(|&i| v.ids[i])
                .collect();
            if missing.is_empty() {
                return Ok(());
            }
            if ports.terminated() {
                return Err(fail(
                    exit::TERMINATED,
                    "terminated while waiting for agents".into(),
                ));
            }
            if started.elapsed() > timeout {
                return Err(fail(
                    exit::AGENT_LOST,
                    format!("agents {missing:?} did not come up within {timeout:?}"),
                ));
            }
            let _ = ports.listener.timed_wait(|_| {}, Duration::from_millis(20));
        }
    }

    /// SIGKILLs battery `i`'s agent and waits until it is gone; `true`: it runs
    /// on another host, so its host's launcher must be asked to.
    #[must_use]
    pub fn kill(&mut self, i: usize) -> bool {
        let row = &mut self.rows[i];
        let remote = row.process.kill(&self.run_id);
        row.latest = None;
        remote
    }
}

impl Index<usize> for Agents {
    type Output = AgentRow;
    fn index(&self, i: usize) -> &AgentRow {
        &self.rows[i]
    }
}

impl IndexMut<usize> for Agents {
    fn index_mut(&mut self, i: usize) -> &mut AgentRow {
        &mut self.rows[i]
    }
}

impl AgentRow {
    /// Its setpoint for tick `k` has arrived.
    pub fn has(&self, k: u64) -> bool {
        self.latest.is_some_and(|s| s.header.tick == k)
    }

    /// The agent's process is gone (it crashed): forget it without signalling its
    /// pid, which the kernel may already have given to another process.
    pub fn forget(&mut self) {
        self.process.forget();
        self.latest = None;
    }
}

impl AgentProcess {
    fn forget(&mut self) {
        self.pid = None;
        self.ready = false;
        self.last_heard = None;
    }

    /// SIGKILLs the process if it is this run's (`run_id`) and waits until it is
    /// gone, then forgets it; `true`: it runs on another host, so its host's
    /// launcher must be asked to.
    #[must_use]
    fn kill(&mut self, run_id: &str) -> bool {
        if self.remote {
            self.forget();
            return true;
        }
        // pid 0 or 1 would signal a process group or init: never; nor a process
        // that is not this run's (an agent on another host announced by a
        // plant not told it is remote, or a pid the kernel gave away again).
        let ours = |pid: u32| {
            std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
                let mut args = c.split(|&b| b == 0);
                args.any(|a| a == b"--run-id") && args.next() == Some(run_id.as_bytes())
            })
        };
        if let Some(pid) = self.pid.take().filter(|&p| p > 1 && ours(p)) {
            // The pid the agent announced for this run.
            sys::signal(pid, sys::SIGKILL);
            // Wait until it is gone, so it sends nothing for this tick.
            let t0 = Instant::now();
            while sys::process_exists(pid) && t0.elapsed() < Duration::from_secs(2) {
                if let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) {
                    if stat.split(") ").nth(1).is_some_and(|s| s.starts_with('Z')) {
                        break; // a zombie sends nothing
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        self.forget();
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RUN_ID: &str = "kill-test";

    fn agent(pid: u32, remote: bool) -> AgentProcess {
        AgentProcess {
            pid: Some(pid),
            ready: true,
            remote,
            ..Default::default()
        }
    }

    /// A process that is not this run's agent is never signalled, whatever pid
    /// was announced; one whose command line names the run is.
    #[test]
    fn only_a_process_of_this_run_is_killed() {
        // One process each; the arguments after `-e CODE --` are only its argv.
        // Perl (Debian's perl-base is essential), not python3: a python3 that is
        // a pyenv shim runs the interpreter as a child, so the pid spawned here
        // would be a wrapper whose command line has lost those arguments.
        // Spawning returns while the kernel may still be setting up the new
        // program's arguments (its /proc cmdline reads empty for a moment): a
        // real agent announces its pid only once it runs, so wait for that too.
        let spawn = |args: &[&str]| {
            let child = std::process::Command::new("perl")
                .args(["-e", "sleep 30", "--"])
                .args(args)
                .spawn()
                .expect("perl");
            let cmdline = format!("/proc/{}/cmdline", child.id());
            let t0 = Instant::now();
            while std::fs::read(&cmdline).map_or(true, |c| c.is_empty())
                && t0.elapsed() < Duration::from_secs(5)
            {
                std::thread::sleep(Duration::from_millis(1));
            }
            child
        };
        // Killed when the test ends, also when it fails.
        struct Reaped(std::process::Child);
        impl Drop for Reaped {
            fn drop(&mut self) {
                let _ = self.0.kill();
                let _ = self.0.wait();
            }
        }
        let mut stranger = Reaped(spawn(&[]));
        let mut ours = Reaped(spawn(&["--run-id", RUN_ID]));
        let mut a = agent(stranger.0.id(), false);
        assert!(!a.kill(RUN_ID));
        assert_eq!(a.pid, None, "forgotten");
        assert!(
            stranger.0.try_wait().expect("wait").is_none(),
            "a process of no run was signalled"
        );
        let mut remote = agent(stranger.0.id(), true);
        assert!(remote.kill(RUN_ID), "a remote agent: its host is asked");
        assert!(stranger.0.try_wait().expect("wait").is_none());
        let mut a = agent(ours.0.id(), false);
        assert!(!a.kill(RUN_ID));
        let status = ours.0.wait().expect("wait");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&status),
            Some(sys::SIGKILL)
        );
    }
}
