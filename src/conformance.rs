//! `bess-hil conformance`: does a program keep the agent contract
//! (agent/CONTRACT.md)? It runs the program as one battery of short real runs and
//! on its own, and reports item by item, each failure naming the rule it broke:
//!
//! 1. lockstep run: it announced itself; it answered every measurement, once, in
//!    tick order, with no sequence gap; it kept the ordering rule on the edge
//!    messages it sent and applied; it exited 0 when the plant said stop; and,
//!    with `expect_identical`, its setpoints are bit-identical to `bess-agent`'s;
//! 2. realtime run: its setpoints arrived by the plant's deadlines (at most twice
//!    the run's own bess-agents' late count + 1 % of ticks: the host's stalls delay
//!    all, though not alike: on a noisy day one run's four identical bess-agents
//!    were 2 405–6 539 late, the worst 1.95× the next;
//!    a failed run is repeated, up to three runs, since a stall of the tested process alone
//!    looks like a slow program; a crash fails at once);
//! 3. alone, with no plant: it exits 3 once the plant is silent for 10 s, and 5 on
//!    SIGTERM.
//!
//! What the lockstep log shows is judged only on a whole log: one that cannot be
//! read, or that its recorder did not finish, leaves those items NOT CHECKED.

use crate::launch::processes::Started;
use crate::launch::{self, agents, RunOptions};
use anyhow::Result;
use bess_bus::{Channel, Namespace, SetpointMsg};
use bess_config::{AgentProgram, ValidScenario};
use bess_run::process::sys;
use bess_run::{Mode, RunArgs};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// One checked item.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    pub name: &'static str,
    /// `None`: not checked (and why in `detail`).
    pub passed: Option<bool>,
    pub detail: String,
}

impl std::fmt::Display for Item {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verdict = match self.passed {
            Some(true) => "PASS",
            Some(false) => "FAIL",
            None => "NOT CHECKED",
        };
        write!(f, "{verdict:<11} {}: {}", self.name, self.detail)
    }
}

pub struct Options<'a> {
    /// The scenario (its file for the processes) and the battery the program runs.
    pub scenario: &'a ValidScenario,
    pub battery: u32,
    pub program: AgentProgram,
    pub ticks: u64,
    pub expect_identical: bool,
    /// Scratch directory for the runs.
    pub out: &'a Path,
}

fn item(name: &'static str, ok: bool, detail: String) -> Item {
    Item {
        name,
        passed: Some(ok),
        detail,
    }
}

/// Runs every check; the items in order.
pub fn check(o: &Options) -> Result<Vec<Item>> {
    // The processes read the shortened scenario from a file.
    let (v, file) = crate::scenarios::with_time(
        o.scenario.clone(),
        &o.scenario.scenario.name,
        None,
        Some(o.ticks),
        o.out,
    )?;
    let i = v.index_of(o.battery).ok_or_else(|| {
        anyhow::anyhow!(
            "the scenario has no battery {} (ids {:?})",
            o.battery,
            v.ids
        )
    })?;
    let run = |mode: Mode, tag: &str| real_run(o, &v, &file, mode, tag);

    // 1. Lockstep.
    let mut items = lockstep_items(o, &v, i, &run(Mode::Lockstep, "lockstep")?);

    // 2. Realtime. A host stall of the tested process alone looks just like a slow
    // program in one run: a failed run is repeated, up to three runs, and it
    // passes if one of them does (a slow program fails all three).
    let mut failed: Vec<String> = Vec::new();
    let realtime = loop {
        let attempt = failed.len() + 1;
        let tag = format!("realtime{attempt}");
        let (r, late, crashed) = realtime_item(run(Mode::Realtime, &tag)?, &v, i, &failed);
        // A crash is not a host stall: it is not run again.
        if r.passed != Some(false) || crashed || attempt == REALTIME_RUNS {
            break r;
        }
        failed.push(late.map_or("no timing".into(), |l| l.to_string()));
    };
    items.push(realtime);

    // 3. Alone: plant loss and SIGTERM.
    items.push(alone(o, &v, &file, Stop::PlantSilent)?);
    items.push(alone(o, &v, &file, Stop::Sigterm)?);
    Ok(items)
}

/// One real run of `v` (from `file`) in `mode` with the program as its battery,
/// in conformance's own folder `tag` (each check replaces the one before it).
fn real_run(
    o: &Options,
    v: &ValidScenario,
    file: &Path,
    mode: Mode,
    tag: &str,
) -> Result<launch::Outcome> {
    let claim = launch::claim::Claim::take(launch::claim::Request {
        what: "bess-hil conformance",
        scenario_name: &v.scenario.name,
        scenario: &v.scenario.name,
        run_id: Some(format!("conf{tag}{}", std::process::id())),
        out: Some(o.out.join(tag)),
        force: true,
    })?;
    launch::run(
        v,
        RunOptions {
            scenario_path: file,
            scenario_folder: None,
            mode,
            policy: bess_run::OverrunPolicy::Skip,
            claim,
            controls: Default::default(),
            record: true,
            segments: Default::default(),
            supervision: Default::default(),
            on_recorder_failure: Default::default(),
            require_space: false,
            agent_programs: vec![(o.battery, o.program.clone())],
            live: Default::default(),
            hosts: None,
        },
    )
}

/// The items of the lockstep run (battery index `i`), judged on its log and on
/// how the program ended. What the log shows is judged only on a whole log: a
/// log that cannot be read, or that its recorder did not finish, is the rig's
/// failure, not the program's.
fn lockstep_items(
    o: &Options,
    v: &ValidScenario,
    i: usize,
    outcome: &launch::Outcome,
) -> Vec<Item> {
    let mut items = Vec::new();
    let loaded = crate::replay::load(&[crate::replay::run_log(&o.out.join("lockstep"))]);
    let rig_failure = match &loaded {
        Err(e) => Some(format!("the lockstep run's log could not be read ({e:#})")),
        Ok((l, _)) if !l.complete => {
            Some("the lockstep run's log is partial (its recorder did not finish it)".to_string())
        }
        Ok(_) => None,
    };
    let log = loaded.ok();
    let setpoints = log
        .as_ref()
        .map(|(l, _)| setpoints_of(l, o.battery))
        .unwrap_or_default();
    let ready = setpoints.iter().filter(|(s, _)| s.ready != 0).count();
    items.push(announced_item(ready, o.battery));
    let answers: Vec<&SetpointMsg> = setpoints
        .iter()
        .map(|(s, _)| s)
        .filter(|s| s.ready == 0)
        .collect();
    let ticks: Vec<u64> = answers.iter().map(|s| s.header.tick).collect();
    let seqs: Vec<u64> = setpoints.iter().map(|(s, _)| s.header.seq).collect();
    let judged = [
        in_order_item(&ticks, v.scenario.time.ticks()),
        gapless_item(&seqs),
        exit_item(outcome, o.battery),
    ];
    if ready > 0 {
        items.extend(judged);
    } else {
        // Nothing after the announcement can be judged when the run never started.
        for i in judged {
            items.push(Item {
                passed: None,
                detail: "the run did not start without its announcement".into(),
                ..i
            });
        }
    }
    items.push(ordering_item(
        log.as_ref().map(|(l, _)| l),
        o.battery,
        &ticks,
    ));
    if o.expect_identical {
        items.push(identical_item(v, i, &answers));
    }
    if let Some(why) = rig_failure {
        for i in items.iter_mut() {
            if i.name != EXITED_ON_STOP {
                i.passed = None;
                i.detail = format!("{why}: not judged");
            }
        }
    }
    items
}

/// Battery `battery`'s setpoint samples in the log, with their log sequence numbers.
fn setpoints_of(log: &bess_recorder::Log, battery: u32) -> Vec<(SetpointMsg, u32)> {
    let topic = Channel::Setpoint.topic();
    log.messages
        .iter()
        .filter(|m| m.topic == topic)
        .filter_map(|m| Some((bess_bus::schema::decode(&m.data, &topic).ok()?, m.sequence)))
        .filter(|(s, _): &(SetpointMsg, u32)| s.header.sender == battery)
        .collect()
}

fn announced_item(ready: usize, battery: u32) -> Item {
    item(
        "announced itself",
        ready > 0,
        if ready > 0 {
            format!("{ready} ready announcement(s) on {}", Channel::Setpoint)
        } else {
            format!(
                "no SetpointMsg with ready = 1 from battery {battery} (contract §3: announce every 50 ms until the first measurement)"
            )
        },
    )
}

/// The answers' ticks are 0, 1, … up to the run's `planned` ticks.
fn in_order_item(ticks: &[u64], planned: u64) -> Item {
    let in_order = ticks.iter().copied().eq(0..planned);
    item(
        "answered every measurement, once, in tick order",
        in_order,
        if in_order {
            format!(
                "{} setpoints for ticks 0–{}",
                ticks.len(),
                ticks.len().saturating_sub(1)
            )
        } else {
            let first_bad = ticks
                .iter()
                .enumerate()
                .find(|(k, t)| **t != *k as u64)
                .map_or(
                    format!("only {} of {planned} ticks answered", ticks.len()),
                    |(k, t)| format!("setpoint {k} carries tick {t}, expected {k}"),
                );
            format!("{first_bad} (contract §4: one SetpointMsg per measurement, header tick = the measurement's)")
        },
    )
}

fn gapless_item(seqs: &[u64]) -> Item {
    let gapless = seqs.iter().copied().eq(1..=seqs.len() as u64);
    item(
        "numbered its samples 1, 2, 3, …",
        gapless,
        if gapless {
            format!("{} setpoint samples without a gap", seqs.len())
        } else {
            "header.seq of bess/setpoint is not 1, 2, 3, … (contract §4: a gap counts as a lost sample)".into()
        },
    )
}

/// How the program's process (as the launcher names it) ended in the run.
fn exit_item(outcome: &launch::Outcome, battery: u32) -> Item {
    let name = format!("(battery {battery})");
    let exit = outcome
        .exits
        .iter()
        .find(|(n, _)| n.ends_with(&name))
        .and_then(|(_, s)| *s);
    let clean = exit.is_some_and(|s| s.code() == Some(0));
    item(
        EXITED_ON_STOP,
        clean,
        match exit {
            Some(s) if clean => format!("{s}"),
            Some(s) => {
                format!("it ended with {s} (contract §6: a measurement with stop = 1 means exit 0)")
            }
            // A crash the launcher saw, and gave up on, is in the report.
            None => match crash_of(outcome, battery) {
                Some(c) => format!(
                    "it crashed ({} at tick {}; contract §6: exit 0 only when the plant says stop)",
                    c.how, c.tick
                ),
                None => "its end is unknown".into(),
            },
        },
    )
}

/// Battery index `i`'s `answers` against `bess-agent`'s setpoints in `sim`.
fn identical_item(v: &ValidScenario, i: usize, answers: &[&SetpointMsg]) -> Item {
    let mut sim = crate::Sim::new(v);
    sim.setpoint_log = Some(Vec::new());
    while !sim.done() {
        sim.step();
    }
    let want: Vec<u64> = sim
        .setpoint_log
        .take()
        .unwrap_or_default()
        .into_iter()
        .filter(|(_, j, _)| *j == i)
        .map(|(_, _, p)| p.to_bits())
        .collect();
    let got: Vec<u64> = answers.iter().map(|s| s.power.to_bits()).collect();
    let first = want.iter().zip(&got).position(|(a, b)| a != b);
    let same = first.is_none() && want.len() == got.len();
    item(
        "setpoints bit-identical to bess-agent",
        same,
        match first {
            None if same => format!("{} setpoints equal bit for bit", got.len()),
            None => format!("{} setpoints, bess-agent gives {}", got.len(), want.len()),
            Some(k) => format!(
                "tick {k}: P = {:?}, bess-agent gives {:?}",
                f64::from_bits(got[k]),
                f64::from_bits(want[k])
            ),
        },
    )
}

/// The item judged on the program's exit status, not on the log.
const EXITED_ON_STOP: &str = "exited 0 when the plant said stop";

/// The first crash of `battery`'s agent the run's supervision saw.
fn crash_of(outcome: &launch::Outcome, battery: u32) -> Option<&crate::report::Crash> {
    outcome
        .report
        .supervision
        .as_ref()?
        .crashes
        .iter()
        .find(|c| c.battery == battery)
}

/// Realtime runs at most: a failed one is repeated (see [`check`]).
const REALTIME_RUNS: usize = 3;

/// The realtime item of one run (after the runs that `failed`, their late
/// counts): its late setpoints against twice the same run's bess-agents' plus 1 %
/// of ticks; its late count; and whether the program crashed in it. A program
/// that crashed fails, whatever its count: the plant counts late setpoints only
/// while the battery has a live agent, so a count after a crash covers only the
/// ticks before it.
fn realtime_item(
    outcome: launch::Outcome,
    v: &ValidScenario,
    i: usize,
    failed: &[String],
) -> (Item, Option<u64>, bool) {
    if let Some(c) = crash_of(&outcome, v.ids[i]) {
        let detail = format!(
            "it crashed during the realtime run ({}, pid {}, seen at tick {} of {}; contract §6: exit 0 only when the plant says stop), so its timing after that was not measured",
            c.how,
            c.pid,
            c.tick,
            v.scenario.time.ticks()
        );
        return (
            item("answered in time (realtime)", false, detail),
            None,
            true,
        );
    }
    let timing = outcome.report.timing.as_ref();
    let late = timing.and_then(|t| t.late_setpoints.get(i).copied());
    // The same run's bess-agents are the baseline: the host's stalls delay them too.
    let baseline = timing.map_or(0, |t| {
        t.late_setpoints
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, &l)| l)
            .max()
            .unwrap_or(0)
    });
    let ticks = v.scenario.time.ticks();
    let allowed = 2 * baseline + ticks / 100;
    let run = if failed.is_empty() {
        String::new()
    } else {
        format!(
            " (run {} of at most {REALTIME_RUNS}: the ones before failed with {} late)",
            failed.len() + 1,
            failed.join(", ")
        )
    };
    let judged = match late {
        Some(late) => item(
            "answered in time (realtime)",
            late <= allowed,
            format!(
                "{late} of {ticks} setpoints late at {} Hz{run}; the run's bess-agents: at most {baseline} (passes up to twice theirs + 1 % of ticks = {allowed}; contract §4: the plant applies what arrived by its deadline)",
                v.scenario.time.tick_rate_hz
            ),
        ),
        None => Item {
            name: "answered in time (realtime)",
            passed: Some(false),
            detail: format!(
                "the realtime run reported no timing{run} ({})",
                outcome.message.unwrap_or_default()
            ),
        },
    };
    (judged, late, false)
}

/// The ordering rule on what the program sent and applied: every edge message it
/// put on the wire carries the tick of a step it answered, and every message its
/// telemetry says it applied at tick k went on the wire before k.
fn ordering_item(log: Option<&bess_recorder::Log>, battery: u32, answered: &[u64]) -> Item {
    let name = "kept the ordering rule";
    let Some(log) = log else {
        return Item {
            name,
            passed: None,
            detail: "no log".into(),
        };
    };
    let answered: std::collections::HashSet<u64> = answered.iter().copied().collect();
    let mut sent = 0;
    let mut applied = 0;
    for m in &log.messages {
        match Channel::parse(&m.topic) {
            Some(Channel::Edge(id)) if id == battery => {
                let Ok(e) = bess_bus::schema::decode::<bess_bus::EdgeMsg>(&m.data, &m.topic) else {
                    continue;
                };
                sent += 1;
                if !answered.contains(&e.header.tick) {
                    return item(
                        name,
                        false,
                        format!(
                            "an edge message to {} carries tick {}, at which it answered no measurement (contract §4: edge messages go out during the step of their tick)",
                            e.to, e.header.tick
                        ),
                    );
                }
            }
            Some(Channel::Telemetry) => {
                let Ok(t) = bess_bus::schema::decode::<bess_bus::TelemetryMsg>(&m.data, &m.topic)
                else {
                    continue;
                };
                if t.header.sender != battery {
                    continue;
                }
                let n = (t.applied_count as usize).min(t.applied.len());
                for a in &t.applied[..n] {
                    applied += 1;
                    if a.wire_tick >= t.header.tick {
                        return item(
                            name,
                            false,
                            format!(
                                "at tick {} it applied a message of agent {} put on the wire at tick {} (contract §4: apply at tick k only messages with header tick < k)",
                                t.header.tick, a.from, a.wire_tick
                            ),
                        );
                    }
                }
            }
            _ => {}
        }
    }
    if sent == 0 && applied == 0 {
        return Item {
            name,
            passed: None,
            detail: "it sent no edge message and reported none applied (no telemetry)".into(),
        };
    }
    item(
        name,
        true,
        format!("{sent} edge messages sent during their steps; {applied} applied, each from an earlier tick"),
    )
}

enum Stop {
    PlantSilent,
    Sigterm,
}

/// Starts the program with a contract of a run that has no plant.
fn alone(o: &Options, v: &ValidScenario, file: &Path, how: Stop) -> Result<Item> {
    let run = RunArgs {
        scenario: file.to_path_buf(),
        run_id: format!("confalone{}", std::process::id()),
        mode: Mode::Realtime,
    };
    let ns = Namespace::of_run(&run.run_id, v)?;
    let contract = agents::write_contract(v, &ns, o.battery, run.mode, o.out)?;
    let launch = agents::AgentLaunch {
        battery: o.battery,
        program: o.program.program.clone().into(),
        args: o.program.args.clone(),
        external: true,
        origin: agents::Origin::Flag,
    };
    let mut command = agents::for_battery(&launch, &[], &run, o.battery, Some(&contract));
    command.stdout(Stdio::null()).stderr(Stdio::null());
    // The program, and the namespace's files, go however this ends.
    let mut owned = Started::new(&run.run_id);
    let agent = owned.start_agent(0, &launch, command)?;
    let started = Instant::now();
    let (name, want, within) = match how {
        Stop::PlantSilent => (
            "exits 3 when the plant is silent",
            3,
            Duration::from_secs_f64(agents::PLANT_DEADLINE_S + 4.0),
        ),
        Stop::Sigterm => ("exits 5 on SIGTERM", 5, Duration::from_secs(3)),
    };
    if let Stop::Sigterm = how {
        std::thread::sleep(Duration::from_secs(1));
        agent.signal(sys::SIGTERM);
    }
    let status = loop {
        if let Some(s) = agent.poll()? {
            break Some(s);
        }
        if started.elapsed() > within {
            agent.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    drop(owned);
    let took = started.elapsed();
    Ok(match status {
        Some(s) if s.code() == Some(want) => item(name, true, format!("{s} after {took:.1?}")),
        Some(s) => item(
            name,
            false,
            format!("it ended with {s} after {took:.1?} (contract §6: exit code {want})"),
        ),
        None => item(
            name,
            false,
            format!("still running after {within:?}: killed (contract §6: exit code {want})"),
        ),
    })
}
