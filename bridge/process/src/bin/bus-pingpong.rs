//! `bess-bus-pingpong`: the bridges' round trip without the runtime around it.
//! Two halves talk over a run's own iceoryx2 services, as the plant and an agent
//! use them, and nothing else runs:
//!
//! - `echo` is battery ID's agent doing no work: woken as the plant wakes an
//!   agent, it answers each measurement with a setpoint of the same tick and wakes
//!   the plant; it exits on the measurement that says stop.
//! - `ping` is the plant: it publishes ROUNDS measurements of battery ID one at a
//!   time, each followed by the agent's wake-up, waits for each setpoint and
//!   prints the round trips' percentiles as JSON; then it sends the stop.
//!
//! Both halves on one host measure iceoryx2's round trip. Each half on its own
//! host with a `bess-bridge` on each (battery ID placed on the echo's host)
//! measures the bridges' round trip: the figure `bess-zenoh-pingpong` is the
//! baseline of.
//!
//!   bess-bus-pingpong echo RUN_ID BATTERIES ID
//!   bess-bus-pingpong ping RUN_ID BATTERIES ID ROUNDS

use anyhow::{anyhow, bail, Context, Result};
use bess_bus::{Channel, Header, MeasurementMsg, Namespace, SetpointMsg, Wake, PLANT_ID};
use std::time::{Duration, Instant};

/// The namespace of the run these halves pose in: its id, its number of
/// batteries (the plant's wake-up takes one notifier per battery) and a rate.
fn namespace(run_id: &str, batteries: &str) -> Result<Namespace> {
    let batteries: usize = batteries.parse().context("BATTERIES")?;
    Namespace::new(run_id, batteries, 1000.0)
}

fn echo(ns: &Namespace, id: u32) -> Result<()> {
    let node = ns.node(&format!("bess_pingpong_echo_{}", std::process::id()))?;
    let measurements = ns.subscriber::<MeasurementMsg, _>(&node, Channel::Measurement(id))?;
    let wake = ns.wake_listener(&node, Wake::Agent(id))?;
    let setpoints = ns.publisher::<SetpointMsg, _>(&node, Channel::Setpoint)?;
    let plant = ns.wake_notifier(&node, Wake::Plant)?;
    println!("echo ready as battery {id}");
    let mut last = Instant::now();
    let mut seq = 0;
    while last.elapsed() < Duration::from_secs(30) {
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(20));
        while let Some(s) = measurements
            .receive()
            .map_err(|e| anyhow!("receive: {e:?}"))?
        {
            let m = *s.payload();
            drop(s);
            if m.stop == 1 {
                return Ok(());
            }
            seq += 1;
            last = Instant::now();
            let header = Header {
                sender: id,
                seq,
                tick: m.header.tick,
                sim_time: m.header.sim_time,
                send_stamp_ns: bess_run::monotonic_ns(),
                ..Default::default()
            };
            bess_bus::send(
                &setpoints,
                SetpointMsg {
                    header,
                    ..Default::default()
                },
            )?;
            plant
                .notify()
                .map_err(|e| anyhow!("waking the plant: {e:?}"))?;
        }
    }
    bail!("no measurement for 30 s")
}

fn ping(ns: &Namespace, id: u32, rounds: usize) -> Result<()> {
    let node = ns.node(&format!("bess_pingpong_ping_{}", std::process::id()))?;
    let measurements = ns.publisher::<MeasurementMsg, _>(&node, Channel::Measurement(id))?;
    let agent = ns.wake_notifier(&node, Wake::Agent(id))?;
    let setpoints = ns.subscriber::<SetpointMsg, _>(&node, Channel::Setpoint)?;
    let wake = ns.wake_listener(&node, Wake::Plant)?;
    let mut seq = 0;
    // One round: measurement of `tick` out, wait until its setpoint is back.
    let mut round = |tick: u64, stop: bool, within: Duration| -> Result<Option<Duration>> {
        seq += 1;
        let header = Header {
            sender: PLANT_ID,
            seq,
            tick,
            sim_time: tick as f64,
            send_stamp_ns: bess_run::monotonic_ns(),
            ..Default::default()
        };
        let t = Instant::now();
        bess_bus::send(
            &measurements,
            MeasurementMsg {
                header,
                stop: u8::from(stop),
                ..Default::default()
            },
        )?;
        agent
            .notify()
            .map_err(|e| anyhow!("waking battery {id}: {e:?}"))?;
        while t.elapsed() < within {
            let _ = wake.timed_wait(|_| {}, Duration::from_millis(10));
            while let Some(s) = setpoints.receive().map_err(|e| anyhow!("{e:?}"))? {
                if s.payload().header.tick == tick {
                    return Ok(Some(t.elapsed()));
                }
            }
        }
        Ok(None)
    };
    // Until the echo answers (its half, or the bridges, may still be starting).
    let t0 = Instant::now();
    let mut tick = 0;
    while round(tick, false, Duration::from_millis(100))?.is_none() {
        tick += 1;
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("no answer from battery {id} within 20 s");
        }
    }
    let mut rtt = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        tick += 1;
        let d = round(tick, false, Duration::from_secs(5))?
            .ok_or_else(|| anyhow!("tick {tick}: no setpoint within 5 s"))?;
        rtt.push(d.as_secs_f64() * 1e6);
    }
    // The stop, which also ends the bridges; no answer comes.
    let _ = round(tick + 1, true, Duration::ZERO)?;
    println!("{}", bess_bridge_process::round_trips_json(&mut rtt));
    Ok(())
}

/// The last of the two halves to go removes the namespace's files (iceoryx2 keeps
/// a management segment per prefix even after a clean stop). A half that still
/// sees a live node after two seconds (a bridge) leaves them to whoever made the
/// host.
fn leave(ns: &Namespace) {
    let t0 = Instant::now();
    while ns.has_live_nodes() && t0.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if !ns.has_live_nodes() {
        bess_bus::remove_namespace_files(&ns.run_id);
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let s = |i: usize| args.get(i).map(String::as_str);
    let usage =
        "usage: bess-bus-pingpong echo RUN_ID BATTERIES ID | ping RUN_ID BATTERIES ID ROUNDS";
    let (Some(mode), Some(run_id), Some(batteries), Some(id)) = (s(0), s(1), s(2), s(3)) else {
        bail!(usage);
    };
    let ns = namespace(run_id, batteries)?;
    let id: u32 = id.parse().context("ID")?;
    // Each half's ports are gone when it returns.
    let result = match (mode, s(4)) {
        ("echo", None) => echo(&ns, id),
        ("ping", Some(rounds)) => match rounds.parse::<usize>().context("ROUNDS")? {
            0 => Err(anyhow!("ROUNDS must be at least 1")),
            rounds => ping(&ns, id, rounds),
        },
        _ => Err(anyhow!(usage)),
    };
    leave(&ns);
    result
}
