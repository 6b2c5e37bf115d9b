//! Runs across hosts (issue 12): a hosts file places the plant (with the recorder
//! and the launcher) on one host and each agent on one host; every host runs a
//! `bess-bridge` that carries the samples between them. `bess-hil run --hosts`
//! is the plant's host: it starts what [`super::run`] starts, but only its own
//! agents, and its bridge. `bess-hil host NAME` ([`run_host`]) is what each other
//! host runs: its bridge, then its agents, which it supervises as the launcher
//! does its own (the plant's kill and start requests reach it through the
//! bridges; its crash and respawn notices go back), until the run's stop reaches
//! them.

use super::*;
use bess_config::{AgentProgram, Placement};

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

/// Starts host `host`'s bridge and waits until it is ready (its ports open).
pub(super) fn start_bridge(h: &Hosts, host: usize, scenario: &str, run_id: &str) -> Result<Proc> {
    let mut c = Command::new(sibling("bess-bridge").context(
        "runs across hosts need bess-bridge: cargo build --release -p bess-bridge-process",
    )?);
    c.args(["--scenario", scenario, "--hosts"])
        .arg(&h.path)
        .args(["--host", h.name(host), "--run-id", run_id]);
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
/// they are done. Returns the exit code.
pub fn run_host(v: &ValidScenario, scenario_path: &Path, h: &Hosts, here: Here) -> Result<u8> {
    let Here {
        name,
        run_id,
        mode,
        supervision,
        agent_programs,
        scratch,
    } = here;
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
    let run_id = bess_bus::sanitize_run_id(run_id);
    let scenario = scenario_path
        .to_str()
        .ok_or_else(|| anyhow!("scenario path is not UTF-8"))?;
    // This host's part of the run is this process's: what dead runs left here
    // goes first, and a second `bess-hil host` with the id is refused.
    let who = format!("bess-hil host {name}");
    if let Some(note) = super::claim::reclaimed_note(&bess_bus::reclaim::reclaim(false, &who)) {
        eprintln!("note: {note}");
    }
    let _owner = super::claim::own_run_id(&run_id, &who, scenario, None)?;
    sys::catch_stop_signals();
    let agent_bin = sibling("bess-agent")?;
    h.check_programs(agent_programs, me)?;
    let folder = scenario_path.parent().unwrap_or(Path::new("."));
    let launches = agents::plan(v, folder, &agent_bin, agent_programs)?;
    let remote: Vec<bool> = (0..v.len()).map(|i| !h.runs_here(v, i, me)).collect();
    let here: Vec<agents::AgentLaunch> = launches
        .iter()
        .zip(&remote)
        .filter(|(_, &elsewhere)| !elsewhere)
        .map(|(l, _)| l.clone())
        .collect();
    for w in agents::check_programs(&here)? {
        eprintln!("warning: {w}");
    }
    // This host's launcher port: the plant's kill and start requests come in
    // through the bridge, crash, respawn and give-up notices go back.
    let ns = bess_bus::Namespace::of_run(&run_id, v)?;
    // This host's external programs get their contract file, as on the plant's.
    let contracts = launches
        .iter()
        .zip(&remote)
        .map(|(l, &elsewhere)| {
            (l.external && !elsewhere)
                .then(|| agents::write_contract(v, &ns, l.battery, mode, scratch))
                .transpose()
        })
        .collect::<Result<Vec<_>>>()?;
    let (node, ports) = match launcher_ports(&ns) {
        Ok(p) => p,
        Err(e) => {
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    let mut bridge = match start_bridge(h, me, scenario, &run_id) {
        Ok(b) => b,
        Err(e) => {
            drop((ports, node));
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    // The one builder of an agent's command line: first starts and respawns alike.
    let spawn = |i: usize| {
        agents::for_battery(
            &launches[i],
            &[],
            (scenario, v.ids[i], &run_id, mode),
            contracts[i].as_deref(),
        )
    };
    // The wall time the agents' CPU is put against.
    let started = Instant::now();
    let mut slots: Vec<Option<Proc>> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    for (i, &elsewhere) in remote.iter().enumerate() {
        if elsewhere || failure.is_some() {
            slots.push(None);
            continue;
        }
        match spawn(i).spawn() {
            Ok(child) => slots.push(Some(Proc::agent(&launches[i], child))),
            Err(e) => {
                failure =
                    Some(anyhow!(e).context(format!("starting {}", launches[i].process_name())));
                slots.push(None);
            }
        }
    }
    let mut supervisor = AgentSupervisor::new(
        v,
        supervision,
        ports,
        remote.clone(),
        bess_bus::host_launcher_id(me),
        launches.clone(),
    );
    if failure.is_none() {
        println!(
            "bess-hil host {name}: bridge and {} agent(s) of run {run_id} started",
            slots.iter().flatten().count()
        );
        // What runs each battery is known only here: the plant's host reports
        // the agents it started itself.
        for (l, _) in launches.iter().zip(&remote).filter(|(_, &r)| !r) {
            let run = l.run();
            if run.external {
                println!(
                    "bess-hil host {name}: battery {}: {} (external program)",
                    run.battery, run.program
                );
            }
        }
    }
    // Until the bridge leaves (it does once the run's stop went through it):
    // serve the plant's requests, restart crashed agents by the scenario's
    // [supervision] policy.
    let mut signalled = false;
    let mut cut_off = false;
    while failure.is_none() {
        let step = (|| -> Result<bool> {
            supervisor.serve_requests(&mut slots, &spawn)?;
            for a in slots.iter_mut().flatten() {
                a.poll()?;
            }
            // An agent that gave up on the plant (no measurement within its
            // deadline): the run is over for this host, whatever the bridge
            // still holds open; a restart would only wait the same way.
            let plant_lost = slots
                .iter()
                .flatten()
                .any(|a| a.status.and_then(|s| s.code()) == Some(i32::from(exit::PLANT_LOST)));
            if plant_lost {
                return Ok(true);
            }
            let now = Instant::now();
            for (i, slot) in slots.iter_mut().enumerate() {
                supervisor.watch(i, slot, now, &spawn)?;
            }
            Ok(false)
        })();
        match step {
            Ok(false) => {}
            Ok(true) => {
                cut_off = true;
                eprintln!(
                    "bess-hil host {name}: an agent lost the plant (exit {}); stopping this host",
                    exit::PLANT_LOST
                );
                break;
            }
            Err(e) => {
                failure = Some(e.context("supervising this host's agents"));
                break;
            }
        }
        // Cut off from the run: the agents would only wait for measurements that
        // cannot come. The plant's host counts them crashed (its host was lost).
        let bridge_status = match bridge.poll() {
            Ok(s) => s,
            Err(e) => {
                failure = Some(e.context("watching bess-bridge"));
                break;
            }
        };
        if let Some(status) = bridge_status {
            if !status.success() {
                cut_off = true;
                eprintln!(
                    "bess-hil host {name}: bess-bridge ended ({}) while the run went on; stopping this host's agents",
                    describe(status)
                );
            }
            break;
        }
        if sys::stop_requested() {
            signalled = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for a in slots.iter_mut().flatten() {
        a.terminate(STOP_WITHIN);
    }
    stop_bridge(&mut bridge, Duration::from_secs(3));
    let AgentSupervisor {
        failures,
        notices,
        requests,
        retired_cpu,
        ..
    } = supervisor;
    drop((notices, requests, node));
    bess_bus::remove_namespace_files(&run_id);
    if let Some(e) = failure {
        return Err(e);
    }
    let mut code = if signalled {
        exit::TERMINATED
    } else {
        exit::OK
    };
    for text in &failures {
        println!("bess-hil host {name}: {text} before the run ended");
    }
    if !signalled && (cut_off || !failures.is_empty()) {
        code = exit::PROCESS_FAILED;
    }
    // What the plant's host cannot measure: this host's agents' CPU (each
    // battery's agents summed over restarts), and the bridge's.
    let wall_s = started.elapsed().as_secs_f64().max(1e-9);
    for (i, a) in slots.iter().enumerate() {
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
    let status = bridge.status.map_or("unknown".into(), describe);
    println!(
        "bess-hil host {name}: {}: {status} {:.2} CPU s",
        bridge.name, bridge.cpu_s
    );
    if !signalled && !bridge.status.is_some_and(|s| s.success()) {
        code = exit::PROCESS_FAILED;
    }
    Ok(code)
}
