//! Same-run baselines for timing figures (this VM's absolute times drift, so every
//! figure is quoted as a ratio against one of these, measured in the same run):
//!
//! - [`sleep_loop`]: a bare absolute-deadline `clock_nanosleep` loop at a rate, with
//!   the plant's skip policy: its lateness and deadline misses are what the machine
//!   gives any periodic task.
//! - [`ping`] / [`pong`]: a raw iceoryx2 ping-pong with the plant→agent→plant
//!   pattern (per peer: a sample and a wake-up, blocking waits, a reply and a
//!   wake-up back), without any of our work in between.

use anyhow::{anyhow, Result};
use bess_bus::{self as ipc, Channel, Ipc, Namespace, Wake};
use bess_run::process::clock;
use bess_run::timing::{percentiles, Percentiles, PercentilesUs};
use iceoryx2::prelude::*;
use serde::Serialize;
use std::time::{Duration, Instant};

/// What a periodic loop achieved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LoopFigures {
    pub rate_hz: f64,
    pub ticks: u64,
    pub lateness: PercentilesUs,
    /// Ticks woken more than a period late.
    pub misses: u64,
    pub miss_rate: f64,
}

/// A bare loop on absolute deadlines for `seconds`; after a miss it skips to the
/// next grid point, as the plant's default policy does.
pub fn sleep_loop(rate_hz: f64, seconds: f64) -> LoopFigures {
    let period = (1e9 / rate_hz).round() as u64;
    let ticks = (seconds * rate_hz).round() as u64;
    let mut lateness = Vec::with_capacity(ticks as usize);
    let mut misses = 0;
    let mut deadline = clock::monotonic_ns();
    for _ in 0..ticks {
        deadline += period;
        clock::sleep_until(deadline);
        let late = clock::monotonic_ns().saturating_sub(deadline);
        lateness.push(late);
        if late > period {
            misses += 1;
            deadline += (late / period) * period;
        }
    }
    LoopFigures {
        rate_hz,
        ticks,
        lateness: percentiles(lateness).into(),
        misses,
        miss_rate: misses as f64 / ticks.max(1) as f64,
    }
}

/// The ping-pong payload: round and the pinger's send stamp.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("bess_hil::BenchPing")]
pub struct Ping {
    pub round: u64,
    pub stamp_ns: u64,
    pub from: u64,
}

/// Up to 64 pong peers, the pinger and a spare.
const MAX_NODES: usize = 66;

fn pubsub(
    node: &Node<Ipc>,
    name: &str,
    publishers: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, Ping, ()>> {
    let service: ServiceName = name
        .try_into()
        .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
    node.service_builder(&service)
        .publish_subscribe::<Ping>()
        .max_publishers(publishers)
        .max_subscribers(2)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(64)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow!("opening {name}: {e:?}"))
}

fn event(
    node: &Node<Ipc>,
    name: &str,
    notifiers: usize,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
    let service: ServiceName = name
        .try_into()
        .map_err(|e| anyhow!("service name {name}: {e:?}"))?;
    node.service_builder(&service)
        .event()
        .max_notifiers(notifiers)
        .max_listeners(2)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| anyhow!("opening {name}: {e:?}"))
}

/// One pong peer: answers every ping until `rounds` were answered or 30 s of silence.
pub fn pong(run_id: &str, id: usize, peers: usize, rounds: u64) -> Result<()> {
    let ns = Namespace::new(run_id, peers, 1000.0)?;
    let node = ns.node(&format!("bench_pong_{id}"))?;
    let pings = pubsub(&node, &format!("bench/ping/{id}"), 1)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let wake = event(&node, &format!("bench/wake/{id}"), 1)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let pongs = pubsub(&node, "bench/pong", peers)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let back = event(&node, "bench/wake/pinger", peers)?
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    println!("ready");
    let mut answered = 0;
    let mut heard = Instant::now();
    // Until the pinger is done with us (it kills us) or silent for 30 s.
    while answered < rounds.saturating_mul(2) && heard.elapsed() < Duration::from_secs(30) {
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(50));
        while let Ok(Some(s)) = pings.receive() {
            let mut p = *s.payload();
            p.from = id as u64;
            ipc::send(&pongs, p)?;
            let _ = back.notify();
            answered += 1;
            heard = Instant::now();
        }
    }
    Ok(())
}

/// Round trips of `rounds` pings to each of `peers` pong processes (already started
/// with [`pong`]): per reply, its arrival minus the ping's send stamp, as the plant
/// measures its chain (it sends to every agent, then waits for every setpoint).
/// Round-trip percentiles and rounds per second (every peer answered): the
/// ceiling of a lockstep plant with as many agents.
pub type PingFigures = (Percentiles, f64);

/// Also returns the rounds per second.
pub fn ping(run_id: &str, peers: usize, rounds: u64) -> Result<PingFigures> {
    let ns = Namespace::new(run_id, peers, 1000.0)?;
    let node = ns.node("bench_ping")?;
    let mut out = Vec::new();
    for id in 0..peers {
        let p = pubsub(&node, &format!("bench/ping/{id}"), 1)?
            .publisher_builder()
            .create()
            .map_err(|e| anyhow!("{e:?}"))?;
        let w = event(&node, &format!("bench/wake/{id}"), 1)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("{e:?}"))?;
        out.push((p, w));
    }
    let pongs = pubsub(&node, "bench/pong", peers)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let wake = event(&node, "bench/wake/pinger", peers)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    // The peers said "ready" before we started; give the connections a moment.
    std::thread::sleep(Duration::from_millis(300));
    let mut rtt = Vec::with_capacity((rounds as usize) * peers);
    let started = Instant::now();
    for round in 0..rounds {
        let mut sent = vec![0u64; peers];
        for (id, (p, w)) in out.iter().enumerate() {
            sent[id] = clock::monotonic_ns();
            ipc::send(
                p,
                Ping {
                    round,
                    stamp_ns: sent[id],
                    from: 0,
                },
            )?;
            let _ = w.notify();
        }
        let mut got = 0;
        let since = Instant::now();
        while got < peers && since.elapsed() < Duration::from_secs(5) {
            while let Ok(Some(s)) = pongs.receive() {
                if s.payload().round == round {
                    rtt.push(clock::monotonic_ns().saturating_sub(s.payload().stamp_ns));
                    got += 1;
                }
            }
            if got < peers {
                let _ = wake.timed_wait(|_| {}, Duration::from_millis(10));
            }
        }
        if got < peers {
            return Err(anyhow!("round {round}: {got} of {peers} pongs within 5 s"));
        }
    }
    Ok((
        percentiles(rtt),
        rounds as f64 / started.elapsed().as_secs_f64(),
    ))
}

/// Synthetic load for the recorder: per tick, what `v`'s plant and agents publish
/// at nominal load (a measurement, a setpoint and a telemetry sample per battery,
/// one plant tick, one wake-up), each agent's samples from its own publisher as in
/// a real run, at `rate_hz` for `seconds`. Returns the samples sent.
pub fn flood(
    v: &bess_config::ValidScenario,
    run_id: &str,
    rate_hz: f64,
    seconds: f64,
) -> Result<u64> {
    use bess_bus::{Header, MeasurementMsg, PlantTickMsg, SetpointMsg, TelemetryMsg};
    let ns = Namespace::of_run(run_id, v)?;
    let node = ns.node("bench_flood")?;
    let measurements = v
        .ids
        .iter()
        .map(|&id| ns.publisher(&node, Channel::Measurement(id)))
        .collect::<Result<Vec<_>>>()?;
    let setpoints = v
        .ids
        .iter()
        .map(|_| ns.publisher(&node, Channel::Setpoint))
        .collect::<Result<Vec<_>>>()?;
    let telemetry = v
        .ids
        .iter()
        .map(|_| ns.publisher(&node, Channel::Telemetry))
        .collect::<Result<Vec<_>>>()?;
    let ticks_out = ns.publisher(&node, Channel::PlantTick)?;
    let wake = ns.wake_notifier(&node, Wake::Plant)?;
    std::thread::sleep(Duration::from_millis(300));
    let period = (1e9 / rate_hz).round() as u64;
    let ticks = (seconds * rate_hz).round() as u64;
    let mut deadline = clock::monotonic_ns();
    let mut sent = 0u64;
    for k in 0..ticks {
        let header = |sender: u32| Header {
            sender,
            seq: k + 1,
            tick: k,
            sim_time: k as f64 * v.scenario.time.step,
            send_stamp_ns: clock::monotonic_ns(),
            ..Default::default()
        };
        for (i, &id) in v.ids.iter().enumerate() {
            ipc::send(
                &measurements[i],
                MeasurementMsg {
                    header: header(0),
                    soc: 0.5,
                    load: 0.1,
                    ..Default::default()
                },
            )?;
            ipc::send(
                &setpoints[i],
                SetpointMsg {
                    header: header(id),
                    power: 0.1,
                    ..Default::default()
                },
            )?;
            ipc::send(
                &telemetry[i],
                TelemetryMsg {
                    header: header(id),
                    compute_ns: 500,
                    ..Default::default()
                },
            )?;
            sent += 3;
        }
        ipc::send(
            &ticks_out,
            PlantTickMsg {
                header: header(0),
                ..Default::default()
            },
        )?;
        sent += 1;
        let _ = wake.notify();
        deadline += period;
        clock::sleep_until(deadline);
        let now = clock::monotonic_ns();
        if now > deadline + period {
            deadline += (now - deadline) / period * period;
        }
    }
    Ok(sent)
}
