//! Runs across hosts (issue 12): a hosts file places the plant (with the recorder
//! and the launcher) on one host and each agent on one host; every host runs a
//! `bess-bridge` that carries the samples between them. `bess-hil run --hosts`
//! is the plant's host: it starts what [`super::run`] starts, but only its own
//! agents, and its bridge. `bess-hil host NAME` ([`run_host`]) is what each other
//! host runs: its bridge, then its agents, which it supervises as the launcher
//! does its own (the plant's kill and start requests reach it through the
//! bridges; its crash and respawn notices go back), until the run's stop reaches
//! them.

use super::processes::{describe, sibling, spawn_announced, Proc, Started, STOP_WITHIN};
use super::watch::AgentSupervisor;
use super::{agents, claim};
use anyhow::{anyhow, Context, Result};
use bess_config::{AgentProgram, Placement, ValidScenario};
use bess_run::process::sys;
use bess_run::{exit, fail, Mode, RunArgs};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A hosts file and the placement it gives the scenario.
#[derive(Debug, Clone)]
pub struct Hosts {
    pub path: PathBuf,
    pub placement: Placement,
}

impl Hosts {
    /// Reads and checks `path` against `v`.
    pub fn load(path: &Path, v: &ValidScenario) -> Result<Hosts> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let placement = bess_config::placement(&text, &path.display().to_string(), v)
            .map_err(|e| fail(exit::ERROR, e.to_string()))?;
        Ok(Hosts {
            path: path.to_path_buf(),
            placement,
        })
    }

    /// Whether battery index `i`'s agent runs on host `host`.
    pub fn runs_here(&self, v: &ValidScenario, i: usize, host: usize) -> bool {
        v.ids
            .get(i)
            .is_some_and(|&id| self.placement.host_of(id) == Some(host))
    }

    fn name(&self, host: usize) -> &str {
        &self.placement.hosts[host].name
    }

    /// Refuses an `--agent-program` for a battery whose agent another host runs:
    /// only the launcher of the battery's own host starts its agent.
    pub fn check_programs(&self, programs: &[(u32, AgentProgram)], here: usize) -> Result<()> {
        for (id, _) in programs {
            let Some(there) = self.placement.host_of(*id).filter(|&h| h != here) else {
                continue;
            };
            let there = self.name(there);
            return Err(fail(
                exit::ERROR,
                format!(
                    "--agent-program {id}=…: battery {id}'s agent runs on host {there:?} ({}), not here on {:?}: give it to `bess-hil host {there} … --agent-program {id}=…` on that host",
                    self.path.display(),
                    self.name(here)
                ),
            ));
        }
        Ok(())
    }
}

/// Starts host `host`'s bridge for run `run` and waits until it is ready (its
/// ports open).
pub(super) fn start_bridge(h: &Hosts, host: usize, run: &RunArgs) -> Result<Proc> {
    let mut c = Command::new(sibling("bess-bridge").context(
        "runs across hosts need bess-bridge: cargo build --release -p bess-bridge-process",
    )?);
    c.args(run.to_args())
        .arg("--hosts")
        .arg(&h.path)
        .args(["--host", h.name(host)]);
    let (child, _, _) = spawn_announced(c, "bess-bridge", "ready", true)?;
    Ok(Proc::new(format!("bess-bridge {}", h.name(host)), child))
}

/// After the run's stop: the bridge leaves by itself once it has passed the last
/// samples on (half a second); told after `within`.
pub(super) fn stop_bridge(p: &mut Proc, within: Duration) {
    let t0 = Instant::now();
    while p.poll().ok().flatten().is_none() && t0.elapsed() < within {
        std::thread::sleep(Duration::from_millis(20));
    }
    p.terminate(Duration::from_secs(5));
}

/// What `bess-hil host` is told about its part of the run.
pub struct Here<'a> {
    /// This host's name in the hosts file.
    pub name: &'a str,
    pub run_id: &'a str,
    pub mode: Mode,
    /// The restart policy for this host's agents.
    pub supervision: bess_config::SupervisionConfig,
    /// External agent programs for this host's batteries, over the scenario's.
    pub agent_programs: &'a [(u32, AgentProgram)],
    /// Where the external programs' contract files go.
    pub scratch: &'a Path,
}

/// `bess-hil host NAME`: this host's bridge and agents for run `run_id`, until
/// they are done. Returns the exit code. Whatever has started when a start
/// fails is stopped, and this host's namespace removed, by the guard that owns
/// it ([`Started`]).
pub fn run_host(v: &ValidScenario, scenario_path: &Path, h: &Hosts, here: Here) -> Result<u8> {
    let me = this_host(h, here.name)?;
    let run_id = bess_bus::sanitize_run_id(here.run_id);
    let scenario = scenario_path
        .to_str()
        .ok_or_else(|| anyhow!("scenario path is not UTF-8"))?;
    // This host's part of the run is this process's: what dead runs left here
    // goes first, and a second `bess-hil host` with the id is refused.
    let who = format!("bess-hil host {}", here.name);
    if let Some(note) = claim::reclaimed_note(&bess_run::reclaim::reclaim(false, &who)) {
        eprintln!("note: {note}");
    }
    let _owner = claim::own_run_id(&run_id, &who, scenario, None)?;
    sys::catch_stop_signals();
    let run = RunArgs {
        scenario: scenario_path.to_path_buf(),
        run_id,
        mode: here.mode,
    };
    let plan = HostPlan::new(v, scenario_path, h, me, run, &here)?;

    let mut started = Started::new(&plan.run.run_id);
    started.open_ports(&plan.ns)?;
    started.bridge = Some(start_bridge(h, me, &plan.run)?);
    // The wall time the agents' CPU is put against.
    let since = Instant::now();
    let failure = plan.start_agents(&mut started).err();
    let mut supervisor = AgentSupervisor::new(
        v,
        here.supervision,
        started.take_ports()?,
        plan.remote.clone(),
        bess_bus::host_launcher_id(me),
        plan.launches.clone(),
    );
    let watched = match failure {
        Some(e) => Err(e),
        None => {
            plan.announce(here.name, &started);
            let spawn = |i: usize| plan.agent_command(i);
            supervise_host(here.name, &mut started, &mut supervisor, &spawn)
        }
    };
    let (failures, retired_cpu) = stop_host(&mut started, supervisor);
    let end = watched?;
    Ok(host_report(
        here.name,
        &started,
        &failures,
        &retired_cpu,
        since,
        end,
    ))
}

/// Host `name`'s index in the hosts file: one that runs agents, not the plant.
fn this_host(h: &Hosts, name: &str) -> Result<usize> {
    let p = &h.placement;
    let me = p.index_of(name).ok_or_else(|| {
        let names: Vec<&str> = p.hosts.iter().map(|h| h.name.as_str()).collect();
        fail(
            exit::ERROR,
            format!(
                "no host {name:?} in {} (its hosts: {names:?})",
                h.path.display()
            ),
        )
    })?;
    if me == p.plant {
        return Err(fail(
            exit::ERROR,
            format!(
                "host {name:?} runs the plant: start the run there with `bess-hil run SCENARIO --hosts {}`",
                h.path.display()
            ),
        ));
    }
    Ok(me)
}

/// What this host starts for the run, settled before anything starts.
struct HostPlan<'a> {
    v: &'a ValidScenario,
    /// The scenario file, run id and mode, as every process of the run is told them.
    run: RunArgs,
    ns: bess_bus::Namespace,
    /// Per battery (file order): what runs its agent, its contract file (this
    /// host's external programs'), and whether another host runs it.
    launches: Vec<agents::AgentLaunch>,
    contracts: Vec<Option<PathBuf>>,
    remote: Vec<bool>,
}

impl<'a> HostPlan<'a> {
    fn new(
        v: &'a ValidScenario,
        scenario_path: &Path,
        h: &Hosts,
        me: usize,
        run: RunArgs,
        here: &Here,
    ) -> Result<HostPlan<'a>> {
        let agent_bin = sibling("bess-agent")?;
        h.check_programs(here.agent_programs, me)?;
        let folder = scenario_path.parent().unwrap_or(Path::new("."));
        let launches = agents::plan(v, folder, &agent_bin, here.agent_programs)?;
        let remote: Vec<bool> = (0..v.len()).map(|i| !h.runs_here(v, i, me)).collect();
        let mine: Vec<agents::AgentLaunch> = launches
            .iter()
            .zip(&remote)
            .filter(|(_, &elsewhere)| !elsewhere)
            .map(|(l, _)| l.clone())
            .collect();
        for w in agents::check_programs(&mine)? {
            eprintln!("warning: {w}");
        }
        // This host's launcher port: the plant's kill and start requests come in
        // through the bridge, crash, respawn and give-up notices go back.
        let ns = bess_bus::Namespace::of_run(&run.run_id, v)?;
        // This host's external programs get their contract file, as on the plant's.
        let contracts = launches
            .iter()
            .zip(&remote)
            .map(|(l, &elsewhere)| {
                (l.external && !elsewhere)
                    .then(|| agents::write_contract(v, &ns, l.battery, run.mode, here.scratch))
                    .transpose()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(HostPlan {
            v,
            run,
            ns,
            launches,
            contracts,
            remote,
        })
    }

    /// The one builder of an agent's command line: first starts and respawns alike.
    fn agent_command(&self, i: usize) -> Command {
        agents::for_battery(
            &self.launches[i],
            &[],
            &self.run,
            self.v.ids[i],
            self.contracts[i].as_deref(),
        )
    }

    /// This host's agents, each into `started`; the first that cannot start is
    /// the error (the ones after it are not started).
    fn start_agents(&self, started: &mut Started) -> Result<()> {
        started.agents = std::iter::repeat_with(|| None).take(self.v.len()).collect();
        for (i, &elsewhere) in self.remote.iter().enumerate() {
            if !elsewhere {
                started.start_agent(i, &self.launches[i], self.agent_command(i))?;
            }
        }
        Ok(())
    }

    /// Says what started here, and what runs each battery that is known only
    /// here: the plant's host reports the agents it started itself.
    fn announce(&self, name: &str, started: &Started) {
        println!(
            "bess-hil host {name}: bridge and {} agent(s) of run {} started",
            started.agents.iter().flatten().count(),
            self.run.run_id
        );
        for (l, _) in self.launches.iter().zip(&self.remote).filter(|(_, &r)| !r) {
            let run = l.run();
            if run.external {
                println!(
                    "bess-hil host {name}: battery {}: {} (external program)",
                    run.battery, run.program
                );
            }
        }
    }
}

/// How this host's part of the run ended.
#[derive(Default)]
struct HostEnd {
    /// Stopped by a signal to `bess-hil host`.
    signalled: bool,
    /// Cut off from the run: an agent lost the plant, or the bridge failed.
    cut_off: bool,
}

/// Until the bridge leaves (it does once the run's stop went through it): serve
/// the plant's requests, restart crashed agents by the scenario's [supervision]
/// policy.
fn supervise_host(
    name: &str,
    started: &mut Started,
    supervisor: &mut AgentSupervisor,
    spawn: &dyn Fn(usize) -> Command,
) -> Result<HostEnd> {
    loop {
        let plant_lost = supervise_agents(&mut started.agents, supervisor, spawn)
            .context("supervising this host's agents")?;
        if plant_lost {
            eprintln!(
                "bess-hil host {name}: an agent lost the plant (exit {}); stopping this host",
                exit::PLANT_LOST
            );
            return Ok(HostEnd {
                cut_off: true,
                ..HostEnd::default()
            });
        }
        // Cut off from the run: the agents would only wait for measurements that
        // cannot come. The plant's host counts them crashed (its host was lost).
        let Some(bridge) = started.bridge.as_mut() else {
            return Ok(HostEnd::default());
        };
        if let Some(status) = bridge.poll().context("watching bess-bridge")? {
            if !status.success() {
                eprintln!(
                    "bess-hil host {name}: bess-bridge ended ({}) while the run went on; stopping this host's agents",
                    describe(status)
                );
            }
            return Ok(HostEnd {
                cut_off: !status.success(),
                ..HostEnd::default()
            });
        }
        if sys::stop_requested() {
            return Ok(HostEnd {
                signalled: true,
                ..HostEnd::default()
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One round over this host's agents: the plant's requests served, exits
/// noticed, due respawns started. `true`: an agent gave up on the plant (no
/// measurement within its deadline): the run is over for this host, whatever
/// the bridge still holds open; a restart would only wait the same way.
fn supervise_agents(
    slots: &mut [Option<Proc>],
    supervisor: &mut AgentSupervisor,
    spawn: &dyn Fn(usize) -> Command,
) -> Result<bool> {
    supervisor.serve_requests(slots, spawn)?;
    for a in slots.iter_mut().flatten() {
        a.poll()?;
    }
    let plant_lost = slots
        .iter()
        .flatten()
        .any(|a| a.status.and_then(|s| s.code()) == Some(i32::from(exit::PLANT_LOST)));
    if plant_lost {
        return Ok(true);
    }
    let now = Instant::now();
    for (i, slot) in slots.iter_mut().enumerate() {
        supervisor.watch(i, slot, now, spawn)?;
    }
    Ok(false)
}

/// Stops this host's agents, then its bridge, then removes its namespace's
/// files. Returns the supervisor's failures and each battery's gone agents' CPU.
fn stop_host(started: &mut Started, supervisor: AgentSupervisor) -> (Vec<String>, Vec<f64>) {
    for a in started.agents.iter_mut().flatten() {
        a.terminate(STOP_WITHIN);
    }
    if let Some(b) = started.bridge.as_mut() {
        stop_bridge(b, Duration::from_secs(3));
    }
    let AgentSupervisor {
        failures,
        notices,
        requests,
        retired_cpu,
        ..
    } = supervisor;
    drop((notices, requests));
    started.remove_namespace();
    (failures, retired_cpu)
}

/// Prints what the plant's host cannot see of this host's part (its failures,
/// its agents' and bridge's ends and CPU) and returns the exit code.
fn host_report(
    name: &str,
    started: &Started,
    failures: &[String],
    retired_cpu: &[f64],
    since: Instant,
    end: HostEnd,
) -> u8 {
    let HostEnd { signalled, cut_off } = end;
    let mut code = if signalled {
        exit::TERMINATED
    } else {
        exit::OK
    };
    for text in failures {
        println!("bess-hil host {name}: {text} before the run ended");
    }
    if !signalled && (cut_off || !failures.is_empty()) {
        code = exit::PROCESS_FAILED;
    }
    // What the plant's host cannot measure: this host's agents' CPU (each
    // battery's agents summed over restarts), and the bridge's.
    let wall_s = since.elapsed().as_secs_f64().max(1e-9);
    for (i, a) in started.agents.iter().enumerate() {
        let Some(a) = a else { continue };
        let cpu_s = retired_cpu[i] + a.cpu_s;
        println!(
            "bess-hil host {name}: {}: {} {cpu_s:.2} CPU s ({:.0} % of a core over {wall_s:.1} s)",
            a.name,
            a.status.map_or("unknown".into(), describe),
            100.0 * cpu_s / wall_s
        );
        if !signalled && !a.status.is_some_and(|s| s.success()) {
            code = exit::PROCESS_FAILED;
        }
    }
    if let Some(bridge) = &started.bridge {
        let status = bridge.status.map_or("unknown".into(), describe);
        println!(
            "bess-hil host {name}: {}: {status} {:.2} CPU s",
            bridge.name, bridge.cpu_s
        );
        if !signalled && !bridge.status.is_some_and(|s| s.success()) {
            code = exit::PROCESS_FAILED;
        }
    }
    code
}
