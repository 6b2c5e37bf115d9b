//! `bess-hil run`: validates, starts the recorder, the plant and one agent process
//! per battery in the run's own iceoryx2 namespace, and supervises them: an agent
//! that exits unplanned is reported to the plant (its battery departs) and, by the
//! `[supervision]` policy, respawned (it rejoins); a dead recorder stops the run
//! unless told to go on. The launcher is the supervisor because it is every
//! agent's parent: only it sees how a process ended, and keeping respawns here
//! leaves the real-time plant loop free of process management. Every way out
//! returns a report of what happened, marked partial when it does not cover the
//! whole scenario.

use super::{exit, fail, plant::OverrunPolicy, Mode};
use crate::report::Report;
use anyhow::{anyhow, Context, Result};
use bess_config::ValidScenario;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

pub struct RunOptions<'a> {
    pub scenario_path: &'a Path,
    pub mode: Mode,
    pub policy: OverrunPolicy,
    pub out: PathBuf,
    /// Run id (namespace); default: scenario name + launcher pid.
    pub run_id: Option<String>,
    /// Real-time overrides for every process (on top of the scenario's `[realtime]`).
    pub controls: RunControls,
    /// Record every sample to `out/run.mcap` (bess-recorder).
    pub record: bool,
    /// Split the log into segments.
    pub segments: super::recorder::SegmentArgs,
    /// Restart policy for unplanned agent exits (the scenario's, or the flags').
    pub supervision: bess_config::SupervisionConfig,
    pub on_recorder_failure: RecorderFailure,
    /// Refuse to start when the output filesystem lacks the estimated log size.
    pub require_space: bool,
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
    child: Child,
    status: Option<std::process::ExitStatus>,
}

impl Proc {
    fn poll(&mut self) -> Result<Option<std::process::ExitStatus>> {
        if self.status.is_none() {
            self.status = self
                .child
                .try_wait()
                .with_context(|| format!("waiting for {}", self.name))?;
        }
        Ok(self.status)
    }
    fn signal(&self, sig: libc::c_int) {
        if self.status.is_none() {
            // SAFETY: kill() on a child pid we own and have not reaped.
            unsafe { libc::kill(self.child.id() as libc::pid_t, sig) };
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

/// An agent exits 0 when the plant ends the run; the plant exits soon after. One
/// that exited 0 this long before the plant left on its own (an unplanned exit).
const CLEAN_EXIT_GRACE: Duration = Duration::from_secs(5);

/// How long the processes of a run get between the decision to stop and SIGKILL.
const STOP_WITHIN: Duration = Duration::from_secs(1);

/// An exit status with the meaning of our exit codes.
fn describe_exit(status: std::process::ExitStatus) -> String {
    let meaning = match status.code().map(|c| c as u8) {
        Some(exit::OK) => "ok",
        Some(exit::PLANT_LOST) => "lost the plant",
        Some(exit::AGENT_LOST) => "lost an agent",
        Some(exit::TERMINATED) => "terminated",
        Some(exit::ERROR) => "error",
        _ => "",
    };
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
    mode: &str,
    out: &str,
    segments: &super::recorder::SegmentArgs,
) -> Result<Child> {
    use std::io::BufRead;
    let mcap = Path::new(out).join("run.mcap");
    let mut child = Command::new(sibling("bess-recorder")?)
        .args([
            "--scenario",
            scenario,
            "--run-id",
            run_id,
            "--mode",
            mode,
            "--report-dir",
            out,
        ])
        .arg("--out")
        .arg(&mcap)
        .args(segments.flags())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting bess-recorder")?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow!("bess-recorder has no stdout"))?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(line) if line.contains("recording") => Ok(child),
        _ => {
            let _ = child.kill();
            let _ = child.wait();
            Err(anyhow!("bess-recorder did not start within 20 s"))
        }
    }
}

/// SIGTERM, then up to 10 s to finish the file, then SIGKILL.
fn stop_recorder(p: &mut Proc) {
    p.signal(libc::SIGTERM);
    let t0 = Instant::now();
    while p.poll().ok().flatten().is_none() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if p.status.is_none() {
        let _ = p.child.kill();
        p.status = p.child.wait().ok();
    }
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
                p.signal(libc::SIGTERM);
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
                    p.signal(libc::SIGTERM);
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

/// The launcher's watch over the agent processes: an unplanned exit is told to the
/// plant and, by the restart budget, answered with a new process after the backoff.
struct AgentSupervisor {
    budget: super::supervisor::RestartBudget,
    respawn_at: Vec<Option<Instant>>,
    /// When an agent exited 0 while the plant still ran.
    clean_exit: Vec<Option<Instant>>,
    failures: Vec<String>,
    notices: iceoryx2::port::publisher::Publisher<crate::ipc::Ipc, crate::ipc::SupervisionMsg, ()>,
    seq: u64,
    /// Batteries the timeline kills: their SIGKILL is planned, not a crash.
    planned_kills: Vec<u32>,
    ids: Vec<u32>,
}

impl AgentSupervisor {
    fn notify(
        &mut self,
        kind: crate::ipc::SupervisionKind,
        i: usize,
        pid: u32,
        status: Option<std::process::ExitStatus>,
    ) -> Result<()> {
        use std::os::unix::process::ExitStatusExt;
        self.seq += 1;
        crate::ipc::send(
            &self.notices,
            crate::ipc::SupervisionMsg {
                header: crate::ipc::Header {
                    sender: crate::ipc::LAUNCHER_ID,
                    seq: self.seq,
                    send_stamp_ns: crate::ipc::monotonic_ns(),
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
    fn watch(
        &mut self,
        i: usize,
        slot: &mut Option<Proc>,
        now: Instant,
        spawn: &dyn Fn(usize) -> Command,
    ) -> Result<()> {
        use crate::ipc::SupervisionKind as Kind;
        use std::os::unix::process::ExitStatusExt;
        let id = self.ids[i];
        if let (Some(p), None) = (slot.as_ref(), self.respawn_at[i]) {
            if let Some(status) = p.status {
                let planned =
                    self.planned_kills.contains(&id) && status.signal() == Some(libc::SIGKILL);
                if planned {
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
                let text = format!("{} (pid {pid}) {}", p.name, describe_exit(status));
                eprintln!("bess-hil: {text} before the run ended");
                self.failures.push(text);
                self.notify(Kind::Crashed, i, pid, Some(status))?;
                // Stopped on request (SIGTERM/SIGINT, exit code 5) is a clean exit.
                let failed =
                    !status.success() && status.code() != Some(i32::from(exit::TERMINATED));
                match self.budget.decide(i, failed, now) {
                    super::supervisor::Decision::Restart { at } => self.respawn_at[i] = Some(at),
                    super::supervisor::Decision::GiveUp(why) => {
                        eprintln!("bess-hil: battery {id} stays without an agent ({why})");
                        self.notify(Kind::GivenUp, i, pid, Some(status))?;
                        *slot = None;
                    }
                }
            }
        }
        if self.respawn_at[i].is_some_and(|at| now >= at) {
            self.respawn_at[i] = None;
            let child = spawn(i)
                .spawn()
                .with_context(|| format!("restarting bess-agent {id}"))?;
            self.notify(Kind::Respawned, i, child.id(), None)?;
            *slot = Some(Proc {
                name: format!("bess-agent {id}"),
                child,
                status: None,
            });
        }
        Ok(())
    }
}

/// Free bytes for an unprivileged writer on the filesystem holding `dir`.
fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs fills the struct we own from a NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    (unsafe { libc::statvfs(path.as_ptr(), &mut st) } == 0)
        .then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

/// The log size a run of `v` should need (see [`super::recorder::LOG_BYTES_PER_AGENT_TICK`]).
pub fn estimated_log_bytes(v: &ValidScenario) -> u64 {
    v.scenario.time.ticks() * v.len() as u64 * super::recorder::LOG_BYTES_PER_AGENT_TICK
}

/// Plays `v` as separate processes. `Err` only when the run could not start;
/// once processes run, every way out (a clean end, a crash, a dead recorder, a
/// signal) returns an [`Outcome`] with a report of what happened up to then.
pub fn run(v: &ValidScenario, o: RunOptions) -> Result<Outcome> {
    let run_id = crate::ipc::sanitize_run_id(&o.run_id.clone().unwrap_or_else(|| {
        let name: String = v
            .scenario
            .name
            .chars()
            .filter(char::is_ascii_alphanumeric)
            .take(12)
            .collect();
        format!("{name}{}", std::process::id())
    }));
    let mode = format!("{:?}", o.mode).to_lowercase();
    let policy = match o.policy {
        OverrunPolicy::CatchUp => "catch-up",
        OverrunPolicy::Skip => "skip",
    };
    let scenario = o
        .scenario_path
        .to_str()
        .ok_or_else(|| anyhow!("scenario path is not UTF-8"))?;
    let out = o
        .out
        .to_str()
        .ok_or_else(|| anyhow!("--out path is not UTF-8"))?;
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {out}"))?;
    if o.record {
        let need = estimated_log_bytes(v);
        if let Some(free) = free_bytes(&o.out).filter(|&free| free < need) {
            let text = format!(
                "{out} has {:.1} MB free; the log of this run needs about {:.1} MB ({} ticks × {} batteries × {} B)",
                free as f64 / 1e6,
                need as f64 / 1e6,
                v.scenario.time.ticks(),
                v.len(),
                super::recorder::LOG_BYTES_PER_AGENT_TICK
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
    let _ = std::fs::remove_file(o.out.join("report.json"));
    let _ = std::fs::remove_file(o.out.join("recording.json"));
    // An earlier run's log in the same directory must not be read as this one's.
    for e in std::fs::read_dir(&o.out).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("run") && name.ends_with(".mcap") {
            let _ = std::fs::remove_file(e.path());
        }
    }
    install_signal_handlers();

    // Everything that can fail without a process running comes first.
    let agent_bin = sibling("bess-agent")?;
    let plant_bin = sibling("bess-plant")?;
    let agent_program = agent_bin
        .to_str()
        .ok_or_else(|| anyhow!("bess-agent path is not UTF-8"))?
        .to_string();
    // The one builder of an agent's command line: first starts and respawns alike.
    let agent_command = |index: usize| {
        let mut c = Command::new(&agent_program);
        c.args(o.controls.agent(index)).args([
            "--scenario",
            scenario,
            "--id",
            &v.ids[index].to_string(),
            "--run-id",
            &run_id,
            "--mode",
            &mode,
        ]);
        c
    };
    // The launcher's own port: crash and respawn notices to the plant.
    let ns = crate::ipc::Namespace::new(&run_id, v.len(), v.scenario.time.tick_rate_hz)?;
    let (node, notices) = match ns
        .node("bess_launcher")
        .and_then(|node| Ok((ns.supervision_publisher(&node)?, node)))
    {
        Ok((notices, node)) => (node, notices),
        Err(e) => {
            crate::ipc::remove_namespace_files(&run_id);
            return Err(e);
        }
    };

    // The recorder first (its subscribers must exist before tick 0), stopped last.
    let recorder = if o.record {
        match start_recorder(scenario, &run_id, &mode, out, &o.segments) {
            Ok(child) => Some(Proc {
                name: "bess-recorder".into(),
                child,
                status: None,
            }),
            Err(e) => {
                drop((notices, node));
                crate::ipc::remove_namespace_files(&run_id);
                return Err(e);
            }
        }
    } else {
        None
    };
    let plant = Command::new(&plant_bin)
        .args([
            "--scenario",
            scenario,
            "--run-id",
            &run_id,
            "--mode",
            &mode,
            "--policy",
            policy,
            "--out",
            out,
        ])
        .args(["--agent-program", &agent_program])
        .args(o.record.then_some("--recorded"))
        .args(o.controls.plant())
        .spawn()
        .context("starting bess-plant");
    let plant = match plant {
        Ok(p) => p,
        Err(e) => {
            if let Some(mut r) = recorder {
                stop_recorder(&mut r);
            }
            drop((notices, node));
            crate::ipc::remove_namespace_files(&run_id);
            return Err(e);
        }
    };
    let mut procs = Processes {
        plant: Proc {
            name: "bess-plant".into(),
            child: plant,
            status: None,
        },
        agents: Vec::new(),
        recorder,
    };
    for index in 0..v.len() {
        match agent_command(index).spawn() {
            Ok(child) => procs.agents.push(Some(Proc {
                name: format!("bess-agent {}", v.ids[index]),
                child,
                status: None,
            })),
            Err(e) => {
                procs.stop(true);
                if let Some(r) = procs.recorder.as_mut() {
                    stop_recorder(r);
                }
                drop(notices);
                drop(node);
                crate::ipc::remove_namespace_files(&run_id);
                return Err(anyhow!(e).context(format!("starting bess-agent {}", v.ids[index])));
            }
        }
    }

    // Agents the timeline kills: their SIGKILL is planned, not a failure.
    let planned_kills: Vec<u32> = v
        .scenario
        .events
        .iter()
        .filter(|e| e.action == bess_config::EventAction::Kill)
        .filter_map(|e| e.battery)
        .collect();
    let mut supervisor = AgentSupervisor {
        budget: super::supervisor::RestartBudget::new(o.supervision, v.len()),
        respawn_at: vec![None; v.len()],
        clean_exit: vec![None; v.len()],
        failures: Vec::new(),
        notices,
        seq: 0,
        planned_kills,
        ids: v.ids.clone(),
    };

    // Supervise until the plant exits or the run must stop.
    let mut stop: Option<(u8, String)> = None;
    let mut recorder_failed: Option<String> = None;
    loop {
        if let Err(e) = procs.poll_all() {
            stop = Some((exit::ERROR, format!("{e:#}")));
            break;
        }
        if STOP.load(Ordering::SeqCst) {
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
        ..
    } = supervisor;
    // Stop: after a clean end the plant has told the agents; otherwise everyone is
    // told now. Either way every process is gone within STOP_WITHIN.
    let decided = stop.is_some() || procs.plant.status.is_some_and(|s| !s.success());
    let killed = procs.stop(decided);
    if let Some(r) = procs.recorder.as_mut() {
        if r.status.is_none() {
            stop_recorder(r);
        }
    }
    drop(notices);
    drop(node);
    // Every process of the run is gone: nothing of its namespace may stay behind.
    crate::ipc::remove_namespace_files(&run_id);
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
    let summary = procs
        .all()
        .map(|p| {
            format!(
                "{}: {}",
                p.name,
                p.status.map_or("unknown".into(), describe_exit)
            )
        })
        .collect::<Vec<_>>()
        .join(", ");

    let mut report = report_of_run(
        v,
        &o.out,
        o.record,
        plant_ok,
        stop.as_ref().map(|s| s.1.as_str()),
    );
    report.failures = failures;
    // Only a run with crashes has a supervision section (a clean run's report
    // equals the in-process one).
    if let Some(sup) = report.supervision.as_mut() {
        sup.policy = budget.policy().as_str().into();
    }
    if let Some(text) = &recorder_failed {
        let at = crate::replay::load_with(
            &[crate::replay::run_log(&o.out)],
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
    if let Err(e) = crate::files::write_json(&o.out.join("report.json"), &report) {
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
    })
}

/// The report of a run that has ended: the plant's own (complete, or partial when
/// it was stopped), or, when the plant left none (it crashed), the report
/// recomputed from the log over what it holds; with neither, an empty one that
/// claims nothing. Recording and schedulability figures come from the log.
fn report_of_run(
    v: &ValidScenario,
    out: &Path,
    recorded: bool,
    plant_ok: bool,
    stopped: Option<&str>,
) -> Report {
    let planned = v.scenario.time.ticks();
    let from_plant = std::fs::read_to_string(out.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Report>(&t).ok());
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
    let mut report = match (from_plant, &log) {
        (Some(r), _) => r,
        (None, Some((l, files))) => match crate::replay::report(l, files) {
            Ok(mut r) => {
                r.coverage.complete = false;
                r.coverage.reason = Some(format!(
                    "{}; the plant left no report: recomputed from the log",
                    stopped.unwrap_or("the plant failed")
                ));
                r
            }
            Err(e) => empty_report(
                v,
                &format!("the plant left no report and the log gives none: {e:#}"),
            ),
        },
        (None, None) => empty_report(v, "the plant left no report and the run was not recorded"),
    };
    report.coverage.ticks_planned = planned;
    if !plant_ok || stopped.is_some() {
        report.coverage.complete = false;
        if report.coverage.reason.is_none() {
            report.coverage.reason = stopped.map(str::to_string);
        }
    }
    if let Some((l, files)) = &log {
        let mut recording = std::fs::read_to_string(out.join("recording.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| crate::replay::recording_of(l, files));
        recording.unfinished = !l.complete;
        report.recording = Some(recording);
        match crate::schedulability::from_log(l) {
            Ok(s) => report.schedulability = Some(s),
            Err(e) => eprintln!("bess-hil: no schedulability report from the log: {e:#}"),
        }
    }
    report
}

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
