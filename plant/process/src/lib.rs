//! `bess-plant`: the emulator that owns time. Per tick k: apply the timeline, send
//! every live agent its measurement (and its links' state) and wake it, collect the
//! setpoints (lockstep: all of tick k; realtime: the latest each agent delivered by
//! the next deadline), publish which setpoints it had in force ([`PlantTickMsg`])
//! and integrate eq. (1).
//!
//! The plant does only what needs its clock: it computes no report (the launcher
//! derives the paper's claims from the log, through the same code as `replay
//! report`) and writes no per-tick files; at the end it writes its own timing
//! ([`bess_bus::run_dir::PLANT_TIMING`]), which only it can measure.
//!
//! Process faults: at a `kill` event the plant SIGKILLs that agent's process (its
//! pid came with its ready announcement) — or, for an agent on another host
//! (`--remote-agents`), asks that host's launcher to (`KillRequested`); at
//! `restart` it asks the launcher, the one builder of agent command lines, for a
//! new one (`bess/supervision`, carried to the agent's host if remote). An agent
//! that stops answering for `agent_deadline` counts as dead from then on. Either
//! way its links go down, which every neighbour learns from its next measurement; a
//! restarted agent rejoins through the funnel-restart handshake.

mod agents;
mod ports;
mod supervised;

use agents::Agents;
use anyhow::{anyhow, Context, Result};
use bess_bus::process::{clock, controls::Controls, sys};
use bess_bus::timing::{summarize, TimingContext};
use bess_bus::{
    self as ipc, exit, fail, Header, MeasurementMsg, Mode, Namespace, OverrunPolicy, PlantTickMsg,
    NO_SETPOINT, PLANT_ID,
};
use bess_config::{EventAction, ValidScenario};
use bess_plant::Plant;
use ports::Ports;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub struct PlantOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub run_id: &'a str,
    pub mode: Mode,
    pub policy: OverrunPolicy,
    /// The run directory, for the plant's timing.
    pub out: Option<PathBuf>,
    /// How long to wait for every agent to come up.
    pub startup_timeout: Duration,
    /// How long an agent may stay silent before it counts as dead.
    pub agent_deadline: Duration,
    pub controls: Controls,
    /// A recorder logs the run: in lockstep, stay within [`RecorderPace::MAX_LAG`]
    /// ticks of it.
    pub recorded: bool,
    /// Batteries whose agents run on another host: killed by a request to that
    /// host's launcher ([`bess_bus::SupervisionKind::KillRequested`]), never by
    /// their pid.
    pub remote_agents: &'a [u32],
}

/// Lockstep runs as fast as the agents answer, far above the rate the queues are
/// sized for; a recorder the host stalls would then lose samples. So a recorded
/// lockstep plant keeps at most `MAX_LAG` ticks ahead of the last tick the recorder
/// logged: a stall slows the run instead of thinning its record. Realtime never
/// waits (the recorder's queues hold a 250 ms stall at the real rate).
struct RecorderPace {
    recorded: Option<u64>,
    gave_up: bool,
}

impl RecorderPace {
    /// Well inside every queue at the scenario rate (≥ 1024 samples per pair).
    const MAX_LAG: u64 = 256;
    /// A recorder silent this long is dead or hung: stop waiting (the launcher
    /// decides what its death means).
    const PATIENCE: Duration = Duration::from_secs(2);

    fn wait(&mut self, ports: &Ports, k: u64) -> Result<()> {
        if self.gave_up || k < Self::MAX_LAG {
            return Ok(());
        }
        let since = Instant::now();
        loop {
            while let Some(s) = ports
                .recorder_progress
                .receive()
                .map_err(|e| anyhow!("receive: {e:?}"))?
            {
                self.recorded = Some(s.payload().header.tick);
            }
            if self.recorded.is_some_and(|r| r + Self::MAX_LAG >= k) || ports.terminated() {
                return Ok(());
            }
            if since.elapsed() > Self::PATIENCE {
                eprintln!(
                    "bess-plant: the recorder logged nothing for {:?} at tick {k}; no longer waiting for it",
                    Self::PATIENCE
                );
                self.gave_up = true;
                return Ok(());
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// Runs the plant; returns its timing and the process exit code.
pub fn run(o: PlantOptions) -> Result<(bess_bus::timing::TimingReport, u8)> {
    let v = o.scenario;
    let n = v.len();
    let time = v.scenario.time;
    let ns = Namespace::new(o.run_id, n, time.tick_rate_hz)?;
    let ports = Ports::open(&ns, v)?;
    // The launcher starts the agents once this line says the plant listens, so
    // that an agent failing at once is told to the plant, which then ends the
    // start at once instead of waiting out its start-up timeout.
    println!("bess-plant: ports open, waiting for {n} agents");
    let plant_controls = o.controls.apply("bess-plant");
    let mut agents = Agents {
        latest: vec![None; n],
        received_ns: vec![0; n],
        pid: vec![None; n],
        controls: vec![Default::default(); n],
        ready: vec![false; n],
        last_heard: vec![None; n],
        late: vec![0; n],
        remote: v
            .ids
            .iter()
            .map(|id| o.remote_agents.contains(id))
            .collect(),
        run_id: o.run_id.to_string(),
        ..Default::default()
    };
    agents.await_ready(
        &ports,
        v,
        &(0..n).collect::<Vec<_>>(),
        o.startup_timeout,
        true,
    )?;
    let mut supervised = supervised::Supervised::new(n);
    // Set when the run must end before its last tick (a signal).
    let mut stopped: Option<String> = None;
    let mut pace = RecorderPace {
        recorded: None,
        gave_up: !(o.recorded && o.mode == Mode::Lockstep),
    };

    let mut plant = Plant::new(v);
    let cpu_start = clock::cpu_seconds(std::process::id()).unwrap_or(0.0);
    // Every tick's timing, summed up at the end (bess_bus::timing).
    let mut tick_log: Vec<PlantTickMsg> = Vec::with_capacity(time.ticks() as usize);
    let (mut changes, mut restarted) = (Vec::new(), Vec::new());
    // One sequence per measurement service (per agent), so readers can count gaps.
    let mut seq = vec![0u64; n];
    let period_ns = (1e9 / time.tick_rate_hz).round() as u64;
    let wall_start = ipc::monotonic_ns();
    let mut deadline = wall_start;
    let mut woke_at = wall_start;
    let leader = v.scenario.trigger.leader;
    // Measurement send stamps of the tick (for the chain latency) and the chain
    // latencies of every setpoint that arrived for its own tick.
    let mut sent_ns = vec![0u64; n];
    let spikes: std::collections::HashMap<u64, f64> = v
        .scenario
        .realtime
        .plant_spikes
        .iter()
        .map(|s| (s.tick, s.ms))
        .collect();
    let mut chain: Vec<u64> = Vec::new(); // lockstep only: no real-time deadline to keep

    'ticks: for k in 0..time.ticks() {
        let t = time.time_of(k);
        changes.clear();
        restarted.clear();
        plant.events_at(k, &mut changes, &mut restarted);
        // Unplanned exits the launcher saw, and the new processes it started
        // (before the kill check below, which would take a newcomer for a zombie).
        supervised.take_notices(&ports, v, &mut agents, &mut plant, (k, t), &mut changes)?;
        if o.mode == Mode::Lockstep {
            // Wait for the newcomers (reading notices: one may crash before it is up).
            let since = Instant::now();
            loop {
                agents.collect(&ports, v)?;
                supervised.take_notices(
                    &ports,
                    v,
                    &mut agents,
                    &mut plant,
                    (k, t),
                    &mut changes,
                )?;
                let waiting: Vec<u32> = supervised
                    .coming()
                    .into_iter()
                    .filter(|&i| !agents.ready[i])
                    .map(|i| v.ids[i])
                    .collect();
                if waiting.is_empty() || ports.terminated() {
                    break;
                }
                if since.elapsed() > o.startup_timeout {
                    return Err(fail(
                        exit::AGENT_LOST,
                        format!(
                            "respawned agents {waiting:?} did not come up within {:?}",
                            o.startup_timeout
                        ),
                    ));
                }
                let _ = ports.listener.timed_wait(|_| {}, Duration::from_millis(10));
            }
        }
        supervised.rejoin_ready(&ports, v, &agents, &mut plant, (k, t), &mut changes)?;
        for i in 0..n {
            if !plant.topology.is_alive(i) && agents.ready[i] && agents.kill(i) {
                supervised.request_kill(&ports, v.ids[i], (k, t))?;
            }
        }
        if !restarted.is_empty() {
            for &i in &restarted {
                // The launcher starts the process (with the same flags as the first).
                supervised.request_restart(&ports, v.ids[i], (k, t))?;
                // Its start-up counts against the same deadline as silence.
                agents.last_heard[i] = Some(Instant::now());
            }
            // Lockstep waits for the newcomers; realtime carries on and lets them
            // catch up (their setpoints count as late until they do).
            if o.mode == Mode::Lockstep {
                agents.await_ready(&ports, v, &restarted, o.startup_timeout, false)?;
            }
        }

        pace.wait(&ports, k)?;
        // Measurements for tick k.
        let average_load = plant.average_load(t);
        for i in (0..n).filter(|&i| plant.topology.is_alive(i)) {
            let mask = plant.link_mask(i);
            seq[i] += 1;
            sent_ns[i] = ipc::monotonic_ns();
            let msg = MeasurementMsg {
                header: Header {
                    sender: PLANT_ID,
                    seq: seq[i],
                    tick: k,
                    sim_time: t,
                    send_stamp_ns: sent_ns[i],
                    ..Default::default()
                },
                soc: plant.batteries[i].soc,
                load: plant.load(i, t),
                average_load: if leader == Some(v.ids[i]) {
                    average_load
                } else {
                    0.0
                },
                links_up: mask,
                connected: plant.topology.is_connected(i) as u8,
                ..Default::default()
            };
            ipc::send(&ports.measurements[i], msg)?;
            ports.wakes[i]
                .notify()
                .map_err(|e| anyhow!("wake agent {}: {e:?}", v.ids[i]))?;
        }

        // Setpoints for tick k.
        let mut lost: Vec<usize> = Vec::new();
        let mut tick_msg = PlantTickMsg::default();
        match o.mode {
            Mode::Lockstep => {
                let since = Instant::now();
                loop {
                    agents.collect(&ports, v)?;
                    // A crash notice ends the wait for that agent at once.
                    supervised.take_notices(
                        &ports,
                        v,
                        &mut agents,
                        &mut plant,
                        (k, t),
                        &mut changes,
                    )?;
                    let waiting: Vec<usize> = (0..n)
                        .filter(|&i| plant.topology.is_alive(i) && !agents.has(i, k))
                        .collect();
                    if waiting.is_empty() {
                        break;
                    }
                    if ports.terminated() {
                        stopped = Some(format!("terminated by a signal at tick {k}"));
                        break 'ticks;
                    }
                    if since.elapsed() > o.agent_deadline {
                        lost = waiting;
                        break;
                    }
                    let _ = ports.listener.timed_wait(|_| {}, Duration::from_millis(10));
                }
            }
            Mode::Realtime => {
                if let Some(ms) = spikes.get(&k) {
                    // An artificial compute spike (timing tests of the overrun policy).
                    let until = clock::monotonic_ns() + (ms * 1e6) as u64;
                    while ipc::monotonic_ns() < until {
                        std::hint::spin_loop();
                    }
                }
                deadline += period_ns;
                // Per tick, as OPAL-RT's monitor shows them: compute time since the
                // last wake-up, idle time left before the deadline, and lateness.
                let before_sleep = ipc::monotonic_ns();
                tick_msg.compute_ns = before_sleep.saturating_sub(woke_at);
                tick_msg.idle_ns = deadline.saturating_sub(before_sleep);
                clock::sleep_until(deadline);
                woke_at = ipc::monotonic_ns();
                let late_ns = woke_at.saturating_sub(deadline);
                tick_msg.deadline_ns = deadline;
                tick_msg.lateness_ns = late_ns;
                if late_ns > period_ns {
                    let periods = late_ns / period_ns;
                    tick_msg.overrun_periods = periods;
                    if o.policy == OverrunPolicy::Skip {
                        deadline += periods * period_ns;
                    }
                }
                if ports.terminated() {
                    stopped = Some(format!("terminated by a signal at tick {k}"));
                    break 'ticks;
                }
                agents.collect(&ports, v)?;
                for i in (0..n).filter(|&i| plant.topology.is_alive(i)) {
                    if !agents.has(i, k) {
                        agents.late[i] += 1;
                        tick_msg.late_setpoints += 1;
                        let silent =
                            agents.last_heard[i].is_none_or(|h| h.elapsed() > o.agent_deadline);
                        if silent {
                            lost.push(i);
                        }
                    }
                }
            }
        }
        // An agent that stopped answering is dead from this tick on: its links go
        // down for its neighbours at the next tick.
        for &i in &lost {
            let how = match agents.pid[i] {
                _ if agents.remote[i] => "went silent on its host",
                Some(pid) if sys::process_exists(pid) => "hung",
                _ => "exited",
            };
            eprintln!(
                "bess-plant: agent {} {how} (silent for {:?}) at tick {k}; dropping its links",
                v.ids[i], o.agent_deadline
            );
            agents
                .deaths
                .push(format!("agent {} {how} at {t:.4} h", v.ids[i]));
            if agents.kill(i) {
                supervised.request_kill(&ports, v.ids[i], (k, t))?;
            }
            plant
                .topology
                .apply(EventAction::Kill, Some(i), None, &mut changes);
        }

        let live = |i: usize| plant.topology.is_alive(i) && !lost.contains(&i);
        let in_force: Vec<_> = (0..n)
            .map(|i| agents.latest[i].filter(|_| live(i)))
            .collect();
        let (powers, _, _) = ipc::setpoint_columns(&in_force);
        for (i, s) in in_force.iter().enumerate() {
            let age = s.map_or(NO_SETPOINT, |s| {
                k.saturating_sub(s.header.tick)
                    .min(u64::from(ipc::AGE_SATURATED)) as u8
            });
            tick_msg.set_age(i, age);
            if s.is_some_and(|s| s.header.tick == k) {
                tick_msg.fresh_setpoints += 1;
                // Lockstep waits for the setpoints, so their arrival is measured; a
                // realtime plant only looks after its sleep (see `bess-hil timing`,
                // which takes the recorder's receive times instead).
                if o.mode == Mode::Lockstep {
                    let c = agents.received_ns[i].saturating_sub(sent_ns[i]);
                    chain.push(c);
                    tick_msg.chain_max_ns = tick_msg.chain_max_ns.max(c);
                }
            }
        }
        tick_msg.header = Header {
            sender: PLANT_ID,
            seq: k + 1,
            tick: k,
            sim_time: t,
            send_stamp_ns: ipc::monotonic_ns(),
            ..Default::default()
        };
        ipc::send(&ports.ticks, tick_msg)?;
        tick_log.push(tick_msg);
        plant.advance(&powers, t, time.step);
        if k % (time.ticks() / 10).max(1) == 0 && k > 0 {
            eprintln!(
                "bess-plant: tick {k}/{} ({:.0} %)",
                time.ticks(),
                100.0 * k as f64 / time.ticks() as f64
            );
        }
    }

    let wall_s = (ipc::monotonic_ns() - wall_start) as f64 / 1e9;
    // Its own CPU over the ticks (the launcher measures the other processes').
    let cpu_s = clock::cpu_seconds(std::process::id()).unwrap_or(0.0) - cpu_start;
    for (i, seq) in seq.iter_mut().enumerate() {
        *seq += 1;
        let stop = MeasurementMsg {
            header: Header {
                sender: PLANT_ID,
                seq: *seq,
                tick: time.ticks(),
                sim_time: time.horizon,
                send_stamp_ns: ipc::monotonic_ns(),
                ..Default::default()
            },
            stop: 1,
            ..Default::default()
        };
        ipc::send(&ports.measurements[i], stop)?;
        let _ = ports.wakes[i].notify();
    }
    let mut timing = summarize(
        &tick_log,
        TimingContext {
            mode: o.mode.as_str(),
            tick_rate_hz: time.tick_rate_hz,
            policy: o.policy.as_str(),
            wall_s,
            chain_ns: &chain,
            late_setpoints: Some(agents.late.clone()),
            batteries: n,
            agent_deaths: agents.deaths.clone(),
            controls: std::iter::once(format!("plant: {}", plant_controls.describe()))
                .chain(
                    (0..n)
                        .map(|i| format!("agent {}: {}", v.ids[i], agents.controls[i].describe())),
                )
                .collect(),
        },
    );
    timing.cpu = vec![bess_bus::timing::ProcessCpu {
        process: "bess-plant".into(),
        cpu_s,
        utilisation: cpu_s / wall_s.max(1e-9),
    }];
    if let Some(dir) = &o.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        // A full disk must not turn a finished run into a failed one: the launcher
        // then takes the timing from the log's plant ticks.
        let path = dir.join(bess_bus::run_dir::PLANT_TIMING);
        if let Err(e) = bess_bus::run_dir::write_json(&path, &timing) {
            eprintln!("bess-plant: warning: {e:#}");
        }
    }
    if let Some(why) = &stopped {
        eprintln!("bess-plant: {why}");
    }
    let code = if stopped.is_some() {
        exit::TERMINATED
    } else {
        exit::OK
    };
    Ok((timing, code))
}
