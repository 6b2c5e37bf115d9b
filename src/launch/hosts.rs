//! Runs across hosts (issue 12): a hosts file places the plant (with the recorder
//! and the launcher) on one host and each agent on one host; every host runs a
//! `bess-bridge` that carries the samples between them. `bess-hil run --hosts`
//! is the plant's host: it starts what [`super::run`] starts, but only its own
//! agents, and its bridge. `bess-hil host NAME` ([`run_host`]) is what each other
//! host runs: its bridge, then its agents, until the run's stop reaches them.

use super::*;
use bess_config::Placement;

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
        // The plant kills and restarts agent processes it can see: on its own host.
        for e in &v.scenario.events {
            let process_event = matches!(
                e.action,
                bess_config::EventAction::Kill | bess_config::EventAction::Restart
            );
            let elsewhere = e
                .battery
                .and_then(|b| placement.host_of(b))
                .is_some_and(|host| host != placement.plant);
            if process_event && elsewhere {
                return Err(fail(
                    exit::ERROR,
                    format!(
                        "the timeline's {:?} of battery {} at t = {} h: its agent runs on another host, \
                         where the plant cannot kill or restart processes (not supported yet); \
                         place it on the plant's host or use isolate/restore",
                        e.action,
                        e.battery.unwrap_or(0),
                        e.at
                    ),
                ));
            }
        }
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

/// `bess-hil host NAME`: this host's bridge and agents for run `run_id`, until
/// they are done. Returns the exit code.
pub fn run_host(
    v: &ValidScenario,
    scenario_path: &Path,
    h: &Hosts,
    name: &str,
    run_id: &str,
    mode: Mode,
) -> Result<u8> {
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
    sys::catch_stop_signals();
    let agent_bin = sibling("bess-agent")?;
    let launches = agents::plan(v, scenario_path, &agent_bin, &[])?;
    if launches.iter().any(|l| l.external) {
        return Err(fail(
            exit::ERROR,
            "external agent programs on other hosts are not supported yet".into(),
        ));
    }
    let mut bridge = start_bridge(h, me, scenario, &run_id)?;
    let mut agents: Vec<Proc> = Vec::new();
    for (i, launch) in launches.iter().enumerate() {
        if !h.runs_here(v, i, me) {
            continue;
        }
        let id = v.ids[i];
        match agents::for_battery(launch, &[], (scenario, id, &run_id, mode), None).spawn() {
            Ok(child) => agents.push(Proc::new(format!("bess-agent {id}"), child)),
            Err(e) => {
                for a in &mut agents {
                    a.terminate(Duration::from_secs(2));
                }
                bridge.terminate(Duration::from_secs(2));
                bess_bus::remove_namespace_files(&run_id);
                return Err(anyhow!(e).context(format!("starting bess-agent {id}")));
            }
        }
    }
    println!(
        "bess-hil host {name}: bridge and {} agent(s) of run {run_id} started",
        agents.len()
    );
    let mut signalled = false;
    loop {
        for a in &mut agents {
            a.poll()?;
        }
        if agents.iter().all(|a| a.status.is_some()) {
            break;
        }
        // Cut off from the run: the agents would only wait for measurements that
        // cannot come. The plant finds them silent and reports them lost.
        if let Some(status) = bridge.poll()? {
            eprintln!(
                "bess-hil host {name}: bess-bridge ended ({}) while the run went on; stopping this host's agents",
                describe(status)
            );
            break;
        }
        if sys::stop_requested() {
            signalled = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for a in &mut agents {
        a.terminate(STOP_WITHIN);
    }
    stop_bridge(&mut bridge, Duration::from_secs(3));
    bess_bus::remove_namespace_files(&run_id);
    let mut code = if signalled {
        exit::TERMINATED
    } else {
        exit::OK
    };
    for a in agents.iter().chain([&bridge]) {
        let status = a.status.map_or("unknown".into(), describe);
        println!("bess-hil host {name}: {}: {status}", a.name);
        if !signalled && !a.status.is_some_and(|s| s.success()) {
            code = exit::PROCESS_FAILED;
        }
    }
    Ok(code)
}
