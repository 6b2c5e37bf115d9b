//! `bess-hil run`: validates, starts the recorder, the plant and one agent process
//! per battery in the run's own iceoryx2 namespace, and supervises them: an agent
//! that exits unplanned is reported to the plant (its battery departs) and, by the
//! `[supervision]` policy, respawned (it rejoins); a dead recorder stops the run
//! unless told to go on. The launcher is the supervisor because it is every
//! agent's parent: only it sees how a process ended, and keeping respawns here
//! leaves the real-time plant loop free of process management. Every way out
//! returns a report of what happened, marked partial when it does not cover the
//! whole scenario.

use bess_bus::{exit, fail, Mode, OverrunPolicy};
pub mod agents;
pub mod claim;
pub mod hosts;
pub mod live;
pub mod supervisor;
pub mod verdict;
mod watch;
use watch::{launcher_ports, AgentSupervisor};

use crate::report::Report;
use anyhow::{anyhow, Context, Result};
use bess_bus::process::{clock, sys};
use bess_bus::run_dir;
use bess_bus::timing::ProcessCpu;
use bess_config::ValidScenario;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

pub struct RunOptions<'a> {
    pub scenario_path: &'a Path,
    /// The folder the scenario's relative paths (agent programs and their
    /// arguments) mean something in: the folder of the file the user named,
    /// when `scenario_path` is a rewritten copy (`--ticks`); `None`: its own.
    pub scenario_folder: Option<&'a Path>,
    pub mode: Mode,
    pub policy: OverrunPolicy,
    /// The run's id (its iceoryx2 namespace) and output directory, owned by this
    /// launcher until the run ends ([`claim::Claim`]).
    pub claim: claim::Claim,
    /// Real-time overrides for every process (on top of the scenario's `[realtime]`).
    pub controls: RunControls,
    /// Record every sample to `out/run.mcap` (bess-recorder).
    pub record: bool,
    /// Split the log into segments.
    pub segments: bess_recorder::SegmentArgs,
    /// Restart policy for unplanned agent exits (the scenario's, or the flags').
    pub supervision: bess_config::SupervisionConfig,
    pub on_recorder_failure: RecorderFailure,
    /// Refuse to start when the output filesystem lacks the estimated log size.
    pub require_space: bool,
    /// External agent programs by battery id, over the scenario's `agent = …`.
    pub agent_programs: Vec<(u32, bess_config::AgentProgram)>,
    /// Start the live observer with the run.
    pub live: live::LiveArgs,
    /// A run across hosts: this is the plant's host; only its agents start here,
    /// with its bridge (`bess-hil host` starts the others').
    pub hosts: Option<hosts::Hosts>,
}

/// `bess-hil run` real-time flags, handed to each child as its own flags.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RunControls {
    /// Pin the plant to CPU N.
    #[arg(long, value_name = "N")]
    pub plant_cpu: Option<usize>,
    /// Pin agents to these CPUs, round robin (e.g. `0` or `0,1`).
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    pub agent_cpus: Vec<usize>,
    /// SCHED_FIFO priority of the plant; agents run one below it.
    #[arg(long, value_name = "PRIO")]
    pub fifo: Option<i32>,
    /// mlockall in every process.
    #[arg(long)]
    pub mlockall: bool,
}

impl RunControls {
    fn flags(cpu: Option<usize>, fifo: Option<i32>, mlockall: bool) -> Vec<String> {
        let mut f = Vec::new();
        if let Some(c) = cpu {
            f.extend(["--cpu".to_string(), c.to_string()]);
        }
        if let Some(p) = fifo {
            f.extend(["--fifo".to_string(), p.to_string()]);
        }
        if mlockall {
            f.push("--mlockall".into());
        }
        f
    }
    fn plant(&self) -> Vec<String> {
        Self::flags(self.plant_cpu, self.fifo, self.mlockall)
    }
    fn agent(&self, index: usize) -> Vec<String> {
        let cpu =
            (!self.agent_cpus.is_empty()).then(|| self.agent_cpus[index % self.agent_cpus.len()]);
        Self::flags(cpu, self.fifo.map(|p| p - 1), self.mlockall)
    }
}

struct Proc {
    name: String,
    /// One of our binaries: its exit codes mean what [`exit`] says.
    ours: bool,
    child: Child,
    status: Option<std::process::ExitStatus>,
    /// CPU seconds it has used, as last read (a zombie's stat still holds its total,
    /// so the reading just before it is reaped is its final figure).
    cpu_s: f64,
}

impl Proc {
    fn new(name: String, child: Child) -> Proc {
        Proc {
            name,
            ours: true,
            child,
            status: None,
            cpu_s: 0.0,
        }
    }
    /// Battery `l`'s agent process, under the name it is reported by.
    fn agent(l: &agents::AgentLaunch, child: Child) -> Proc {
        Proc {
            ours: !l.external,
            ..Proc::new(l.process_name(), child)
        }
    }
    /// How it ended, with the meaning of our exit codes where it is ours.
    fn ended(&self) -> String {
        match self.status {
            None => "unknown".into(),
            Some(s) if self.ours => describe_exit(s),
            Some(s) => describe(s),
        }
    }
    fn poll(&mut self) -> Result<Option<std::process::ExitStatus>> {
        if self.status.is_none() {
            if let Some(cpu) = clock::cpu_seconds(self.child.id()) {
                self.cpu_s = cpu;
            }
            self.status = self
                .child
                .try_wait()
                .with_context(|| format!("waiting for {}", self.name))?;
        }
        Ok(self.status)
    }
    fn signal(&self, sig: i32) {
        if self.status.is_none() {
            // A child of ours that has not been reaped: the pid is still its own.
            sys::signal(self.child.id(), sig);
        }
    }
    /// SIGTERM, up to `grace` to finish, then SIGKILL; it is reaped either way.
    fn terminate(&mut self, grace: Duration) {
        self.signal(sys::SIGTERM);
        let t0 = Instant::now();
        while self.poll().ok().flatten().is_none() && t0.elapsed() < grace {
            std::thread::sleep(Duration::from_millis(20));
        }
        if self.status.is_none() {
            let _ = self.child.kill();
            self.status = self.child.wait().ok();
        }
    }
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating bess-hil")?;
    let path = exe.with_file_name(name);
    if path.exists() {
        Ok(path)
    } else {
        Err(anyhow!(
            "{} not found next to {} (build every binary: `cargo build --release`)",
            name,
            exe.display()
        ))
    }
}

/// How long the processes of a run get between the decision to stop and SIGKILL.
const STOP_WITHIN: Duration = Duration::from_secs(1);

/// An exit status with the meaning of our exit codes.
fn describe_exit(status: std::process::ExitStatus) -> String {
    let meaning = status.code().map_or("", |c| exit::meaning(c as u8));
    if meaning.is_empty() {
        describe(status)
    } else {
        format!("{} ({meaning})", describe(status))
    }
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

/// Starts bess-recorder and waits until it records (it prints one line then).
fn start_recorder(
    scenario: &str,
    run_id: &str,
    mode: Mode,
    out: &str,
    segments: &bess_recorder::SegmentArgs,
) -> Result<Child> {
    let mcap = Path::new(out).join(run_dir::LOG);
    let mut c = Command::new(sibling("bess-recorder")?);
    c.args([
        "--scenario",
        scenario,
        "--run-id",
        run_id,
        "--mode",
        mode.as_str(),
        "--report-dir",
        out,
    ])
    .arg("--out")
    .arg(&mcap)
    .args(segments.flags());
    Ok(spawn_announced(c, "bess-recorder", "recording", false)?.0)
}

/// Spawns a helper process and waits up to 20 s for the first line of its stdout,
/// which must contain `ready`; the lines after it (and with `echo` that line too)
/// are passed on to ours. Returns the child, that line, and the thread passing
/// the rest on (it ends with the child's stdout).
fn spawn_announced(
    mut c: Command,
    name: &str,
    ready: &str,
    echo: bool,
) -> Result<(Child, String, std::thread::JoinHandle<()>)> {
    use std::io::BufRead;
    let mut child = c
        .stdout(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {name}"))?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow!("{name} has no stdout"))?;
    let (tx, rx) = std::sync::mpsc::channel();
    let echo_thread = std::thread::spawn(move || {
        let mut lines = std::io::BufReader::new(stdout).lines();
        let first = lines.next().and_then(|l| l.ok()).unwrap_or_default();
        if echo {
            println!("{first}");
        }
        let _ = tx.send(first);
        for line in lines.map_while(|l| l.ok()) {
            println!("{line}");
        }
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(line) if line.contains(ready) => Ok((child, line, echo_thread)),
        _ => {
            // It may have failed at once (its error is on our stderr).
            let exited = (0..10).find_map(|_| {
                std::thread::sleep(Duration::from_millis(20));
                child.try_wait().ok().flatten()
            });
            let _ = child.kill();
            let _ = child.wait();
            Err(match exited {
                Some(status) => fail(
                    exit::ERROR,
                    format!("{name} failed before it was ready ({})", describe(status)),
                ),
                None => anyhow!("{name} did not start within 20 s"),
            })
        }
    }
}

/// SIGTERM, then up to 10 s to finish the file, then SIGKILL.
fn stop_recorder(p: &mut Proc) {
    p.terminate(Duration::from_secs(10));
}

/// `bess-hil run` supervision flags: each overrides the scenario's `[supervision]`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SupervisionArgs {
    /// After an agent process exits unplanned (not a scenario `kill`): never (its
    /// battery departs, the run completes without it), on-failure (respawn after a
    /// signal or an exit code other than 5 = stopped on request), always (respawn
    /// after any exit). Default: the scenario's `[supervision] restart`, else never.
    #[arg(long, value_name = "POLICY", value_parser = parse_restart)]
    pub restart: Option<bess_config::RestartPolicy>,
    /// At most N restarts of one battery's agent within --restart-window-s; past
    /// that the battery stays without an agent (default: the scenario's, else 5).
    #[arg(long, value_name = "N")]
    pub max_restarts: Option<u32>,
    /// The sliding window of --max-restarts (default: the scenario's, else 60 s).
    #[arg(long, value_name = "SECONDS")]
    pub restart_window_s: Option<f64>,
    /// Wait this long after an exit before starting the new process (default: the
    /// scenario's, else 100 ms).
    #[arg(long, value_name = "MS")]
    pub restart_backoff_ms: Option<f64>,
    /// If bess-recorder dies: stop the run (default), or continue without a record
    /// (the report says so and the exit code is 8).
    #[arg(long, value_enum, default_value = "stop")]
    pub on_recorder_failure: RecorderFailure,
    /// Refuse to start a recorded run when the output filesystem has less free space
    /// than the log is estimated to need (without it: a warning).
    #[arg(long)]
    pub require_space: bool,
}

fn parse_restart(s: &str) -> Result<bess_config::RestartPolicy, String> {
    s.parse()
}

impl SupervisionArgs {
    /// The scenario's settings with these flags on top, checked like the file's.
    pub fn over(
        &self,
        mut c: bess_config::SupervisionConfig,
    ) -> Result<bess_config::SupervisionConfig> {
        c.restart = self.restart.unwrap_or(c.restart);
        c.max_restarts = self.max_restarts.unwrap_or(c.max_restarts);
        c.window_s = self.restart_window_s.unwrap_or(c.window_s);
        c.backoff_ms = self.restart_backoff_ms.unwrap_or(c.backoff_ms);
        if !(c.window_s.is_finite() && c.window_s > 0.0) {
            return Err(fail(
                exit::ERROR,
                format!(
                    "--restart-window-s {}: must be a positive number of seconds",
                    c.window_s
                ),
            ));
        }
        if !(c.backoff_ms.is_finite() && (0.0..=60_000.0).contains(&c.backoff_ms)) {
            return Err(fail(
                exit::ERROR,
                format!(
                    "--restart-backoff-ms {}: must lie in 0..=60000",
                    c.backoff_ms
                ),
            ));
        }
        Ok(c)
    }
}

/// What `bess-recorder`'s death does to the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum RecorderFailure {
    /// Stop the run: a HIL run without its record has lost its evidence.
    #[default]
    Stop,
    /// Keep going without a record; the report says when recording stopped.
    Continue,
}

/// A finished (or stopped) run: its report, the launcher's exit code, and what
/// went wrong when the code is not OK.
pub struct Outcome {
    pub report: Report,
    pub code: u8,
    pub message: Option<String>,
    /// How each process of the run ended, by name (`bess-agent 2` → its exit code
    /// or signal; `None` if unknown): the last process of each battery.
    pub exits: Vec<(String, Option<std::process::ExitStatus>)>,
}

/// The run's processes and what the launcher has decided about them.
struct Processes {
    plant: Proc,
    /// One slot per battery (file order); `None` once given up.
    agents: Vec<Option<Proc>>,
    recorder: Option<Proc>,
}

impl Processes {
    fn all(&self) -> impl Iterator<Item = &Proc> {
        std::iter::once(&self.plant).chain(self.agents.iter().flatten())
    }
    fn poll_all(&mut self) -> Result<()> {
        self.plant.poll()?;
        for a in self.agents.iter_mut().flatten() {
            a.poll()?;
        }
        Ok(())
    }
    /// Every process of the run (not the recorder) is gone within [`STOP_WITHIN`]:
    /// told with SIGTERM (the plant writes its partial report, agents stop), then
    /// SIGKILL. Returns the names of those that had to be killed.
    fn stop(&mut self, tell: bool) -> Vec<String> {
        if tell {
            for p in self.all() {
                p.signal(sys::SIGTERM);
            }
        }
        let since = Instant::now();
        loop {
            let _ = self.poll_all();
            if self.all().all(|p| p.status.is_some()) || since.elapsed() >= STOP_WITHIN {
                break;
            }
            // After a clean end the plant has told the agents; give them half the
            // time on their own before telling them again.
            if !tell && since.elapsed() >= STOP_WITHIN / 2 {
                for p in self.all() {
                    p.signal(sys::SIGTERM);
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut killed = Vec::new();
        let procs = std::iter::once(&mut self.plant).chain(self.agents.iter_mut().flatten());
        for p in procs.filter(|p| p.status.is_none()) {
            let _ = p.child.kill();
            p.status = p.child.wait().ok();
            killed.push(p.name.clone());
        }
        killed
    }
}

/// The log size a run of `v` should need (see [`bess_recorder::LOG_BYTES_PER_AGENT_TICK`]).
pub fn estimated_log_bytes(v: &ValidScenario) -> u64 {
    v.scenario.time.ticks() * v.len() as u64 * bess_recorder::LOG_BYTES_PER_AGENT_TICK
}

/// Plays `v` as separate processes. `Err` only when the run could not start;
/// once processes run, every way out (a clean end, a crash, a dead recorder, a
/// signal) returns an [`Outcome`] with a report of what happened up to then.
pub fn run(v: &ValidScenario, o: RunOptions) -> Result<Outcome> {
    let run_id = o.claim.run_id.clone();
    let out_dir = o.claim.out.clone();
    let (mode, policy) = (o.mode, o.policy);
    let scenario = o
        .scenario_path
        .to_str()
        .ok_or_else(|| anyhow!("scenario path is not UTF-8"))?;
    let out = out_dir
        .to_str()
        .ok_or_else(|| anyhow!("--out path is not UTF-8"))?;
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {out}"))?;
    if o.record {
        let need = estimated_log_bytes(v);
        if let Some(free) = sys::free_bytes(&out_dir).filter(|&free| free < need) {
            let text = format!(
                "{out} has {:.1} MB free; the log of this run needs about {:.1} MB ({} ticks × {} batteries × {} B)",
                free as f64 / 1e6,
                need as f64 / 1e6,
                v.scenario.time.ticks(),
                v.len(),
                bess_recorder::LOG_BYTES_PER_AGENT_TICK
            );
            if o.require_space {
                return Err(fail(
                    exit::ERROR,
                    format!("{text}; refusing (--require-space)"),
                ));
            }
            eprintln!(
                "warning: {text}; recording may stop early (--require-space refuses instead)"
            );
        }
    }
    for stale in [
        run_dir::REPORT,
        run_dir::RECORDING,
        run_dir::PLANT_TIMING,
        run_dir::LIVE,
    ] {
        let _ = std::fs::remove_file(out_dir.join(stale));
    }
    // An earlier run's log in the same directory must not be read as this one's.
    for e in std::fs::read_dir(&out_dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("run") && name.ends_with(".mcap") {
            let _ = std::fs::remove_file(e.path());
        }
    }
    sys::catch_stop_signals();

    // Everything that can fail without a process running comes first.
    let agent_bin = sibling("bess-agent")?;
    let plant_bin = sibling("bess-plant")?;
    if let Some(h) = &o.hosts {
        h.check_programs(&o.agent_programs, h.placement.plant)?;
    }
    let folder = o
        .scenario_folder
        .unwrap_or_else(|| o.scenario_path.parent().unwrap_or(Path::new(".")));
    let launches = agents::plan(v, folder, &agent_bin, &o.agent_programs)?;
    // Only this host's programs are to be found here.
    let here: Vec<agents::AgentLaunch> = launches
        .iter()
        .enumerate()
        .filter(|(i, _)| {
            o.hosts
                .as_ref()
                .is_none_or(|h| h.runs_here(v, *i, h.placement.plant))
        })
        .map(|(_, l)| l.clone())
        .collect();
    for w in agents::check_programs(&here)? {
        eprintln!("warning: {w}");
    }
    let ns = bess_bus::Namespace::of_run(&run_id, v)?;
    // External programs get a contract file: what to open, with which QoS.
    let contracts = launches
        .iter()
        .map(|l| {
            l.external
                .then(|| agents::write_contract(v, &ns, l.battery, mode, &out_dir))
                .transpose()
        })
        .collect::<Result<Vec<_>>>()?;
    // The one builder of an agent's command line: first starts and respawns alike.
    let agent_command = |index: usize| {
        agents::for_battery(
            &launches[index],
            &o.controls.agent(index),
            (scenario, v.ids[index], &run_id, mode),
            contracts[index].as_deref(),
        )
    };
    // The launcher's own port: crash and respawn notices to the plant. With it
    // the card `bess-hil live --run-id` reads to attach (it goes with the
    // namespace files).
    let ports = bess_bus::write_scenario_card(&run_id, o.scenario_path)
        .and_then(|()| launcher_ports(&ns))
        .map(|(node, (notices, requests))| (node, notices, requests));
    let (node, notices, requests) = match ports {
        Ok(ports) => ports,
        Err(e) => {
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };

    // The recorder first (its subscribers must exist before tick 0), stopped last.
    let recorder = if o.record {
        match start_recorder(scenario, &run_id, mode, out, &o.segments) {
            Ok(child) => Some(Proc::new("bess-recorder".into(), child)),
            Err(e) => {
                drop((notices, requests, node));
                bess_bus::remove_namespace_files(&run_id);
                return Err(e);
            }
        }
    } else {
        None
    };
    // The live observer next, so that it sees tick 0 too.
    let mut observer = match live::start(&o.live, o.scenario_path, &run_id, &out_dir) {
        Ok(p) => p,
        Err(e) => {
            if let Some(mut r) = recorder {
                stop_recorder(&mut r);
            }
            drop((notices, requests, node));
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    // Across hosts: this host's bridge, before the plant announces anything.
    let mut bridge = match o
        .hosts
        .as_ref()
        .map(|h| hosts::start_bridge(h, h.placement.plant, scenario, &run_id))
        .transpose()
    {
        Ok(b) => b,
        Err(e) => {
            if let Some(mut r) = recorder {
                stop_recorder(&mut r);
            }
            if let Some(l) = observer.as_mut() {
                l.stop();
            }
            drop((notices, requests, node));
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    // Agents on other hosts: `bess-hil host` starts and watches those; the plant
    // asks it to kill them.
    let remote: Vec<bool> = (0..v.len())
        .map(|i| {
            o.hosts
                .as_ref()
                .is_some_and(|h| !h.runs_here(v, i, h.placement.plant))
        })
        .collect();
    let remote_ids: Vec<String> = (0..v.len())
        .filter(|&i| remote[i])
        .map(|i| v.ids[i].to_string())
        .collect();
    let mut plant = Command::new(&plant_bin);
    plant
        .args([
            "--scenario",
            scenario,
            "--run-id",
            &run_id,
            "--mode",
            mode.as_str(),
            "--policy",
            policy.as_str(),
            "--out",
            out,
        ])
        .args(o.record.then_some("--recorded"))
        .args(
            (!remote_ids.is_empty())
                .then(|| ["--remote-agents".to_string(), remote_ids.join(",")])
                .into_iter()
                .flatten(),
        )
        .args(o.controls.plant());
    let plant = spawn_announced(plant, "bess-plant", "ports open", false).map(|(c, ..)| c);
    let plant = match plant {
        Ok(p) => p,
        Err(e) => {
            if let Some(b) = bridge.as_mut() {
                b.terminate(Duration::from_secs(2));
            }
            if let Some(mut r) = recorder {
                stop_recorder(&mut r);
            }
            if let Some(l) = observer.as_mut() {
                l.stop();
            }
            drop((notices, requests, node));
            bess_bus::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    let mut procs = Processes {
        plant: Proc::new("bess-plant".into(), plant),
        agents: Vec::new(),
        recorder,
    };
    for (index, &elsewhere) in remote.iter().enumerate() {
        if elsewhere {
            procs.agents.push(None);
            continue;
        }
        match agent_command(index).spawn() {
            Ok(child) => procs
                .agents
                .push(Some(Proc::agent(&launches[index], child))),
            Err(e) => {
                procs.stop(true);
                if let Some(b) = bridge.as_mut() {
                    b.terminate(Duration::from_secs(2));
                }
                if let Some(r) = procs.recorder.as_mut() {
                    stop_recorder(r);
                }
                if let Some(l) = observer.as_mut() {
                    l.stop();
                }
                drop((notices, requests, node));
                bess_bus::remove_namespace_files(&run_id);
                return Err(
                    anyhow!(e).context(format!("starting {}", launches[index].process_name()))
                );
            }
        }
    }

    let mut supervisor = AgentSupervisor::new(
        v,
        o.supervision,
        (notices, requests),
        remote,
        bess_bus::LAUNCHER_ID,
        launches.clone(),
    );

    // Supervise until the plant exits or the run must stop.
    let mut stop: Option<(u8, String)> = None;
    let mut recorder_failed: Option<String> = None;
    loop {
        if let Err(e) = procs.poll_all() {
            stop = Some((exit::ERROR, format!("{e:#}")));
            break;
        }
        if sys::stop_requested() {
            stop = Some((exit::TERMINATED, "terminated by a signal".into()));
            break;
        }
        if procs.plant.status.is_some() {
            break;
        }
        if recorder_failed.is_none() {
            if let Some(status) = procs
                .recorder
                .as_mut()
                .and_then(|r| r.poll().ok().flatten())
            {
                let text = format!("bess-recorder died ({}) while recording", describe(status));
                eprintln!("bess-hil: {text}");
                recorder_failed = Some(text.clone());
                if o.on_recorder_failure == RecorderFailure::Stop {
                    stop = Some((
                        exit::PROCESS_FAILED,
                        format!("{text}; run stopped (--on-recorder-failure continue keeps going)"),
                    ));
                    break;
                }
            }
        }
        if let Some(l) = observer.as_mut() {
            l.watch();
        }
        if let Err(e) = supervisor.serve_requests(&mut procs.agents, &agent_command) {
            stop = Some((exit::ERROR, format!("restarting an agent: {e:#}")));
            break;
        }
        let now = Instant::now();
        let watched = procs
            .agents
            .iter_mut()
            .enumerate()
            .try_for_each(|(i, slot)| supervisor.watch(i, slot, now, &agent_command));
        if let Err(e) = watched {
            stop = Some((exit::ERROR, format!("supervising the agents: {e:#}")));
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let AgentSupervisor {
        budget,
        mut failures,
        notices,
        requests,
        retired_cpu,
        remote,
        ..
    } = supervisor;
    // Stop: after a clean end the plant has told the agents; otherwise everyone is
    // told now. Either way every process is gone within STOP_WITHIN.
    let decided = stop.is_some() || procs.plant.status.is_some_and(|s| !s.success());
    let killed = procs.stop(decided);
    // The bridge passes the remote agents' last samples on, then leaves.
    if let Some(b) = bridge.as_mut() {
        hosts::stop_bridge(b, Duration::from_secs(3));
        if !b.status.is_some_and(|s| s.success()) {
            let how = b.status.map_or("unknown".into(), describe);
            failures.push(format!("{} ended ({how})", b.name));
        }
    }
    if let Some(r) = procs.recorder.as_mut() {
        if r.status.is_none() {
            stop_recorder(r);
        }
    }
    if let Some(l) = observer.as_mut() {
        l.stop();
    }
    drop((notices, requests, node));
    // An observer attached from outside (`bess-hil live`) leaves when it sees the
    // run's stop; give it a moment to close its ports before the files go.
    let t0 = Instant::now();
    while ns.has_live_nodes() && t0.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(20));
    }
    // Every process of the run is gone: nothing of its namespace may stay behind.
    bess_bus::remove_namespace_files(&run_id);
    for k in &killed {
        failures.push(format!(
            "{k} did not stop within {STOP_WITHIN:?} and was killed"
        ));
    }
    let plant_status = procs.plant.status;
    let plant_ok = plant_status.is_some_and(|s| s.success());
    if !plant_ok && stop.is_none() {
        let text = format!(
            "bess-plant failed ({})",
            plant_status.map_or("unknown".into(), describe)
        );
        stop = Some((exit::ERROR, text.clone()));
    }
    if let Some(text) = &recorder_failed {
        failures.push(text.clone());
    }
    let exits: Vec<(String, Option<std::process::ExitStatus>)> =
        procs.all().map(|p| (p.name.clone(), p.status)).collect();
    let summary = procs
        .all()
        .map(|p| format!("{}: {}", p.name, p.ended()))
        .collect::<Vec<_>>()
        .join(", ");

    let mut report = report_of_run(
        v,
        &out_dir,
        o.record,
        plant_ok,
        stop.as_ref().map(|s| s.1.as_str()),
        o.hosts.as_ref(),
    );
    // Agents a bridge reported gone with their host, and crashes another host's
    // launcher saw: a fault of the rig, as a crash this launcher saw is.
    let host_lost = bess_bus::SupervisionMsg {
        exit_code: bess_bus::HOST_LOST,
        ..Default::default()
    }
    .how();
    for c in report.supervision.iter().flat_map(|s| &s.crashes) {
        let elsewhere = v.index_of(c.battery).is_some_and(|i| remote[i]);
        if c.how == host_lost {
            failures.push(format!(
                "battery {}: its host was lost at tick {}",
                c.battery, c.tick
            ));
        } else if elsewhere {
            failures.push(format!(
                "battery {}: its agent on another host (pid {}) crashed at tick {} ({})",
                c.battery, c.pid, c.tick, c.how
            ));
        }
    }
    report.failures = failures;
    // What ran each battery this launcher started: another host's are known
    // there (its `bess-hil host` prints them), not here.
    report.agents = launches
        .iter()
        .zip(&remote)
        .filter(|(_, &elsewhere)| !elsewhere)
        .map(|(l, _)| l.run())
        .collect();
    // CPU of every process of the run over its ticks: the plant measured its own,
    // the launcher read its other children's (each battery's agents summed). An
    // agent on another host is not measured here: its `bess-hil host` prints it.
    if let Some(timing) = report.timing.as_mut() {
        let wall_s = timing.wall_s;
        let agents = (0..v.len()).filter(|&i| !remote[i]).map(|i| {
            let cpu_s = retired_cpu[i] + procs.agents[i].as_ref().map_or(0.0, |p| p.cpu_s);
            ProcessCpu {
                process: launches[i].process_name(),
                cpu_s,
                utilisation: cpu_s / wall_s.max(1e-9),
            }
        });
        timing.cpu.extend(agents);
        if let Some(s) = report.schedulability.as_mut() {
            let known: Vec<String> = s.cpu.iter().map(|c| c.process.clone()).collect();
            s.cpu.extend(
                timing
                    .cpu
                    .iter()
                    .filter(|c| !known.contains(&c.process))
                    .cloned(),
            );
        }
    }
    // Only a run with crashes has a supervision section (a clean run's report
    // equals the in-process one).
    if let Some(sup) = report.supervision.as_mut() {
        sup.policy = budget.policy().as_str().into();
        if remote.iter().any(|&r| r) {
            // Each host restarts its own agents by its own `--restart`.
            sup.policy += " (the plant's host; the others' by their bess-hil host)";
        }
    }
    if let Some(text) = &recorder_failed {
        let at = crate::replay::load_with(
            &[crate::replay::run_log(&out_dir)],
            bess_recorder::ReadOptions { skip_corrupt: true },
        )
        .ok()
        .and_then(|(l, _)| crate::replay::last_tick(&l))
        .map_or("before its first tick".to_string(), |k| {
            format!("after tick {k}")
        });
        // The reason already says why when the death stopped the run.
        report.coverage.reason = Some(match report.coverage.reason.take() {
            Some(r) => format!("recording stopped {at}; {r}"),
            None => format!("recording stopped {at}: {text}"),
        });
    }
    if let Err(e) = run_dir::write_json(&out_dir.join(run_dir::REPORT), &report) {
        eprintln!("bess-hil: warning: {e:#} (the report is printed below)");
    }
    let (code, message) = match stop {
        Some((code, text)) => (code, Some(format!("{text} ({summary})"))),
        None if !report.failures.is_empty() => (
            exit::PROCESS_FAILED,
            Some(format!(
                "the run completed, but: {}",
                report.failures.join("; ")
            )),
        ),
        None => (exit::OK, None),
    };
    Ok(Outcome {
        report,
        code,
        message,
        exits,
    })
}

/// The report of a run that has ended, computed in one place: the paper's claims
/// by `replay report` on the run's log (over what it holds; partial when it does
/// not cover the scenario), the timing as the plant measured it (else from the
/// log's plant ticks), recording and schedulability figures from the log. Without
/// a log the report claims nothing and says why.
fn report_of_run(
    v: &ValidScenario,
    out: &Path,
    recorded: bool,
    plant_ok: bool,
    stopped: Option<&str>,
    hosts: Option<&hosts::Hosts>,
) -> Report {
    let planned = v.scenario.time.ticks();
    let plant_timing = std::fs::read_to_string(out.join(run_dir::PLANT_TIMING))
        .ok()
        .and_then(|t| serde_json::from_str::<bess_bus::timing::TimingReport>(&t).ok());
    let log = recorded
        .then(|| {
            crate::replay::load_with(
                &[crate::replay::run_log(out)],
                bess_recorder::ReadOptions { skip_corrupt: true },
            )
        })
        .and_then(|r| {
            r.map_err(|e| eprintln!("bess-hil: the run's log is unreadable: {e:#}"))
                .ok()
        });
    let mut report = match &log {
        Some((l, files)) => crate::replay::report(l, files)
            .unwrap_or_else(|e| empty_report(v, &format!("the log gives no report: {e:#}"))),
        None if recorded => empty_report(v, "the run's log is missing or unreadable"),
        None => empty_report(v, NOT_RECORDED),
    };
    if plant_timing.is_some() {
        report.timing = plant_timing;
    }
    report.coverage.ticks_planned = planned;
    if !plant_ok || stopped.is_some() {
        report.coverage.complete = false;
        // Why the run ended early first, then what that left in the log.
        let why = stopped.unwrap_or("the plant failed");
        report.coverage.reason = Some(match report.coverage.reason.take() {
            Some(r) => format!("{why}; {r}"),
            None => why.to_string(),
        });
    }
    if let Some((l, files)) = &log {
        let mut recording = std::fs::read_to_string(out.join(run_dir::RECORDING))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| crate::replay::recording_of(l, files));
        recording.unfinished = !l.complete;
        report.recording = Some(recording);
        match crate::replay::timing::from_log(l) {
            Ok(mut s) => {
                if let Some(h) = hosts {
                    match crate::replay::timing::per_host(l, v, &h.placement, &s.late_setpoints) {
                        Ok(per) => s.chain_per_host = per,
                        Err(e) => eprintln!("bess-hil: no chain latency per host: {e:#}"),
                    }
                }
                report.schedulability = Some(s)
            }
            // A log without a tick has nothing to say about timing.
            Err(e) if report.coverage.ticks_covered > 0 => {
                eprintln!("bess-hil: no schedulability report from the log: {e:#}")
            }
            Err(_) => {}
        }
    }
    report
}

/// The coverage reason of a run without a recorder.
pub const NOT_RECORDED: &str =
    "not recorded (--no-record): the paper's claims are not measured, only the plant's timing";

/// A report that claims nothing: no tick was measured.
fn empty_report(v: &ValidScenario, reason: &str) -> Report {
    let mut r = crate::report::Metrics::new(v).report(&bess_plant::Plant::new(v));
    r.scenario = v.scenario.name.clone();
    r.coverage = crate::report::Coverage {
        complete: false,
        reason: Some(reason.into()),
        ticks_planned: v.scenario.time.ticks(),
        ticks_covered: 0,
        ..Default::default()
    };
    r
}
