//! Offline replay of a recorded run: the report recomputed from the MCAP log alone.
//!
//! The log carries the scenario (attachment), every setpoint, edge sample and agent
//! event. The replay re-runs the deterministic plant model with the recorded
//! setpoints and feeds the same [`Metrics`] the live plant fed, in tick order: for a
//! lockstep run the report is identical to the live one.

use crate::ipc::{AgentEventMsg, EdgeMsg, SetpointMsg};
use crate::report::{Metrics, Report};
use crate::sim::advance_and_observe;
use anyhow::{anyhow, Context, Result};
use bess_config::ValidScenario;
use bess_plant::Plant;
use bess_recorder::Log;
use std::collections::BTreeMap;

/// The scenario attached to a log.
pub fn scenario_of(log: &Log) -> Result<ValidScenario> {
    let text = log
        .attachments
        .get("scenario.toml")
        .ok_or_else(|| anyhow!("the log has no scenario.toml attachment"))?;
    let text = std::str::from_utf8(text).context("scenario.toml is not UTF-8")?;
    Ok(bess_config::from_str(text, "scenario.toml (from the log)")?)
}

fn decode<T: serde::de::DeserializeOwned>(data: &[u8], topic: &str) -> Result<T> {
    cdr::deserialize::<T>(data).map_err(|e| anyhow!("decoding a {topic} message: {e}"))
}

/// Recomputes the run's report from its log.
pub fn report(log: &Log) -> Result<Report> {
    let v = scenario_of(log)?;
    let n = v.len();
    let time = v.scenario.time;
    let mut setpoints: BTreeMap<u64, Vec<SetpointMsg>> = BTreeMap::new();
    let mut edges: BTreeMap<u64, Vec<EdgeMsg>> = BTreeMap::new();
    let mut events: BTreeMap<u64, Vec<AgentEventMsg>> = BTreeMap::new();
    for m in &log.messages {
        if m.topic == "bess/setpoint" {
            let s: SetpointMsg = decode(&m.data, &m.topic)?;
            if s.ready == 0 {
                setpoints.entry(s.header.tick).or_default().push(s);
            }
        } else if m.topic.starts_with("bess/edge/") {
            let e: EdgeMsg = decode(&m.data, &m.topic)?;
            edges.entry(e.header.tick).or_default().push(e);
        } else if m.topic == "bess/agent_event" {
            let e: AgentEventMsg = decode(&m.data, &m.topic)?;
            events.entry(e.header.tick).or_default().push(e);
        }
    }
    let mut plant = Plant::new(&v);
    let mut metrics = Metrics::new(&v);
    let mut latest: Vec<Option<SetpointMsg>> = vec![None; n];
    let (mut changes, mut restarted) = (Vec::new(), Vec::new());
    for k in 0..time.ticks() {
        let t = time.time_of(k);
        changes.clear();
        plant.events_at(k, &mut changes, &mut restarted);
        for e in edges.get(&k).into_iter().flatten() {
            metrics.on_message(&e.to_message(), t);
        }
        for e in events.get(&k).into_iter().flatten() {
            metrics.on_agent_event(e.header.sender, &e.to_event(), e.header.sim_time);
        }
        for s in setpoints.get(&k).into_iter().flatten() {
            if let Some(i) = v.index_of(s.header.sender) {
                latest[i] = Some(*s);
            }
        }
        // What the plant applied: the latest setpoint of a live agent (realtime may
        // apply an older one when a setpoint was late).
        let live: Vec<bool> = (0..n).map(|i| plant.topology.is_alive(i)).collect();
        for i in 0..n {
            if !live[i] {
                latest[i] = None;
            }
        }
        let (powers, estimates, rates) = crate::ipc::setpoint_columns(&latest);
        advance_and_observe(
            &mut plant,
            &mut metrics,
            k,
            t,
            time.step,
            &powers,
            &estimates,
            &rates,
            !changes.is_empty() || k == 0,
        );
    }
    let mut r = metrics.report(&plant);
    r.scenario = v.scenario.name.clone();
    Ok(r)
}
