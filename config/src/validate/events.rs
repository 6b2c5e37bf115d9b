//! The timeline (`[[event]]`): times within the horizon and in order, the battery
//! or link each action names, and state transitions that make sense (no isolating
//! an isolated battery, no bringing up a link that is up).

use super::topology::Topology;
use super::Problems;
use crate::schema::{Event, EventAction, Scenario};

/// The state the events have brought the batteries and links to so far.
struct Timeline {
    isolated: Vec<bool>,
    killed: Vec<bool>,
    link_down: Vec<bool>,
    /// Time of the latest event so far.
    last_at: f64,
}

/// Events: order, references, state transitions, each event in turn.
pub(super) fn check_events(p: &mut Problems, s: &Scenario, topology: &Topology) {
    let mut timeline = Timeline {
        isolated: vec![false; topology.ids.len()],
        killed: vec![false; topology.ids.len()],
        link_down: vec![false; topology.edges.len()],
        last_at: 0.0,
    };
    for (k, ev) in s.events.iter().enumerate() {
        check_event_time(p, k, ev, s.time.horizon, &mut timeline.last_at);
        use EventAction::*;
        match ev.action {
            Isolate | Restore | Kill | Restart => {
                check_battery_event(p, k, ev, topology, &mut timeline)
            }
            LinkDown | LinkUp => check_link_event(p, k, ev, topology, &mut timeline),
        }
    }
}

/// Event `k` lies in [0, horizon) and not before the previous one.
fn check_event_time(p: &mut Problems, k: usize, ev: &Event, horizon: f64, last_at: &mut f64) {
    let f = |x: &str| format!("event[{k}].{x}");
    if !(ev.at.is_finite() && ev.at >= 0.0 && ev.at < horizon) {
        p.add(
            f("at"),
            ev.at,
            format!("must lie in [0, horizon = {horizon}) to take effect"),
        );
    }
    if ev.at < *last_at {
        p.add(
            f("at"),
            ev.at,
            format!("events must be in time order, but the previous one is at {last_at}"),
        );
    }
    *last_at = last_at.max(ev.at);
}

/// Isolate, restore, kill or restart: names an existing `battery` (no `link`) in
/// the state the action leaves.
fn check_battery_event(
    p: &mut Problems,
    k: usize,
    ev: &Event,
    topology: &Topology,
    timeline: &mut Timeline,
) {
    use EventAction::*;
    let f = |x: &str| format!("event[{k}].{x}");
    if ev.link.is_some() {
        p.add(
            f("link"),
            format!("{:?}", ev.link),
            "not used by this action; use `battery`",
        );
    }
    let Some(id) = ev.battery else {
        p.add(
            f("battery"),
            "missing",
            format!("{:?} needs `battery`", ev.action),
        );
        return;
    };
    let Some(i) = topology.index_of(id) else {
        p.add(f("battery"), id, "battery does not exist");
        return;
    };
    let (flag, want, verb) = match ev.action {
        Isolate => (&mut timeline.isolated, false, "already isolated"),
        Restore => (&mut timeline.isolated, true, "not isolated"),
        Kill => (&mut timeline.killed, false, "already killed"),
        _ => (&mut timeline.killed, true, "not killed"),
    };
    if flag[i] != want {
        p.add(
            f("action"),
            format!("{:?}", ev.action),
            format!("battery {id} is {verb} at that time"),
        );
    }
    flag[i] = !want;
}

/// Link down or up: names a graph edge as `link` (no `battery`) in the state the
/// action leaves.
fn check_link_event(
    p: &mut Problems,
    k: usize,
    ev: &Event,
    topology: &Topology,
    timeline: &mut Timeline,
) {
    let f = |x: &str| format!("event[{k}].{x}");
    if ev.battery.is_some() {
        p.add(
            f("battery"),
            format!("{:?}", ev.battery),
            "not used by this action; use `link`",
        );
    }
    let Some([a, b]) = ev.link else {
        p.add(
            f("link"),
            "missing",
            format!("{:?} needs `link = [a, b]`", ev.action),
        );
        return;
    };
    let Some(l) = topology.edge_between_ids(a, b) else {
        p.add(
            f("link"),
            format!("[{a}, {b}]"),
            "not an edge of graph.edges",
        );
        return;
    };
    let down = matches!(ev.action, EventAction::LinkDown);
    if timeline.link_down[l] == down {
        let state = if down { "already down" } else { "not down" };
        p.add(
            f("action"),
            format!("{:?}", ev.action),
            format!("link [{a}, {b}] is {state} at that time"),
        );
    }
    timeline.link_down[l] = down;
}
