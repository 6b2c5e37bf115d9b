//! The plant's bookkeeping of the agent processes: latest setpoints, pids (for
//! `kill` events), readiness, liveness, late setpoints.

use super::ports::Ports;
use anyhow::{anyhow, Result};
use bess_bus::process::{controls::InForce, sys};
use bess_bus::{exit, fail, SetpointMsg};
use bess_config::ValidScenario;
use std::time::{Duration, Instant};

/// Per-agent bookkeeping of the plant.
#[derive(Default)]
pub(super) struct Agents {
    pub latest: Vec<Option<SetpointMsg>>,
    /// When the plant received `latest` (CLOCK_MONOTONIC ns).
    pub received_ns: Vec<u64>,
    pub pid: Vec<Option<u32>>,
    pub controls: Vec<InForce>,
    pub ready: Vec<bool>,
    pub last_heard: Vec<Option<Instant>>,
    pub late: Vec<u64>,
    pub deaths: Vec<String>,
    /// Per battery: its agent runs on another host (its pid is not ours to signal).
    pub remote: Vec<bool>,
    /// The run's id: a pid is signalled only if its command line names it.
    pub run_id: String,
}

impl Agents {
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
            self.last_heard[i] = Some(Instant::now());
            if p.ready != 0 {
                self.ready[i] = true;
                self.pid[i] = Some(p.pid).filter(|&p| p > 1);
                self.controls[i] = InForce {
                    requested: p.controls_requested,
                    granted: p.controls_granted,
                };
            } else {
                self.latest[i] = Some(p);
                self.received_ns[i] = bess_bus::monotonic_ns();
            }
        }
        Ok(())
    }

    pub fn has(&self, i: usize, k: u64) -> bool {
        self.latest[i].is_some_and(|s| s.header.tick == k)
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
                if crashed && v.index_of(m.battery).is_some_and(|i| !self.ready[i]) {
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
                .filter(|&&i| !self.ready[i])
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

    /// The agent's process is gone (it crashed): forget it without signalling its
    /// pid, which the kernel may already have given to another process.
    pub fn forget(&mut self, i: usize) {
        self.pid[i] = None;
        self.ready[i] = false;
        self.latest[i] = None;
        self.last_heard[i] = None;
    }

    /// SIGKILLs battery `i`'s agent and waits until it is gone; `true`: it runs
    /// on another host, so its host's launcher must be asked to.
    #[must_use]
    pub fn kill(&mut self, i: usize) -> bool {
        if self.remote[i] {
            self.forget(i);
            return true;
        }
        // pid 0 or 1 would signal a process group or init: never; nor a process
        // that is not this run's (an agent on another host announced by a
        // plant not told it is remote, or a pid the kernel gave away again).
        let ours = |pid: u32| {
            std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
                let mut args = c.split(|&b| b == 0);
                args.any(|a| a == b"--run-id") && args.next() == Some(self.run_id.as_bytes())
            })
        };
        if let Some(pid) = self.pid[i].take().filter(|&p| p > 1 && ours(p)) {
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
        self.forget(i);
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agents(pid: u32, remote: bool) -> Agents {
        Agents {
            latest: vec![None],
            received_ns: vec![0],
            pid: vec![Some(pid)],
            controls: vec![Default::default()],
            ready: vec![true],
            last_heard: vec![None],
            late: vec![0],
            remote: vec![remote],
            run_id: "kill-test".into(),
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
        let mut ours = Reaped(spawn(&["--run-id", "kill-test"]));
        let mut a = agents(stranger.0.id(), false);
        assert!(!a.kill(0));
        assert_eq!(a.pid[0], None, "forgotten");
        assert!(
            stranger.0.try_wait().expect("wait").is_none(),
            "a process of no run was signalled"
        );
        let mut remote = agents(stranger.0.id(), true);
        assert!(remote.kill(0), "a remote agent: its host is asked");
        assert!(stranger.0.try_wait().expect("wait").is_none());
        let mut a = agents(ours.0.id(), false);
        assert!(!a.kill(0));
        let status = ours.0.wait().expect("wait");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&status),
            Some(sys::SIGKILL)
        );
    }
}
