//! Timeline faults in the deterministic runner: agent kill/restart and link flaps.
//! After every fault the survivors keep their funnels, the rejoining edge restarts
//! its funnel, and both ends of every edge hold opposite terms (Σ z_i = 0).

mod common;

use bess_agent::Estimator;
use bess_config::{Event, EventAction};
use bess_hil::Sim;

fn event(at: f64, action: EventAction, battery: Option<u32>, link: Option<[u32; 2]>) -> Event {
    Event {
        at,
        action,
        battery,
        link,
    }
}

fn assert_sums_below(sums: [f64; 2], bound: f64) {
    for (e, s) in Estimator::BOTH.iter().zip(sums) {
        assert!(s.abs() < bound, "{e:?}: Σ z_i = {s}");
    }
}

fn play(events: Vec<Event>) -> (bess_hil::Report, [f64; 2]) {
    let v = common::load_with("case1-event", |s| {
        s.time.horizon = 6.0;
        s.events = events;
    });
    let mut sim = Sim::new(&v);
    while !sim.done() {
        sim.step();
    }
    let sums = Estimator::BOTH.map(|e| {
        sim.agents
            .iter()
            .flatten()
            .map(|a| a.agent().estimator(e).state())
            .sum::<f64>()
    });
    (sim.report(), sums)
}

#[test]
fn killed_and_restarted_agent_rejoins_inside_a_restarted_funnel() {
    let (r, sums) = play(vec![
        event(3.0, EventAction::Kill, Some(2), None),
        event(3.5, EventAction::Restart, Some(2), None),
    ]);
    println!("{r}");
    common::assert_funnel_held(&r);
    for e in &r.estimators {
        // Edges 1–2 and 2–3 restart when agent 2 comes back.
        assert_eq!(e.guard.funnel_restarts, 2, "{}", e.estimator);
        assert!(e.steady_error.is_some());
    }
    // The dead agent's z left with it, so Σ z_i over the others restarted from
    // ≈ −z_2 (≈ 1e-3) and decays as e^{−k_r t} (Phase C): ≈ 4e-6 of it after 2.5 h.
    // A lasting H_ij ≠ −H_ji would instead hold Σ z_i near k·ΔH/k_r ≈ 1e-3.
    assert_sums_below(sums, 1e-7);
}

#[test]
fn link_flaps_keep_the_funnel_and_the_symmetry() {
    // Down and up on the same tick: messages in flight from before are stale.
    let (r, sums) = play(vec![
        event(2.0, EventAction::LinkDown, None, Some([2, 3])),
        event(2.0, EventAction::LinkUp, None, Some([2, 3])),
        event(4.0, EventAction::LinkDown, None, Some([1, 2])),
        event(4.2, EventAction::LinkUp, None, Some([1, 2])),
    ]);
    common::assert_funnel_held(&r);
    assert_sums_below(sums, 1e-9);
}

#[test]
fn under_ten_percent_drops_the_ends_of_an_edge_disagree_only_briefly() {
    let v = common::load("fault-lossy-links");
    let mut sim = Sim::new(&v);
    let (mut longest, mut mismatched_ticks, mut run) =
        (0u64, 0u64, std::collections::HashMap::new());
    while !sim.done() {
        sim.step();
        for (a, b, x, y) in common::live_edges(&sim, &v) {
            for e in Estimator::BOTH {
                let held = |agent: &bess_agent::Agent, peer: u32| {
                    agent
                        .estimator(e)
                        .edge(peer)
                        .and_then(|l| l.held().map(|h| h.h))
                };
                let (hx, hy) = (held(x, v.ids[b]), held(y, v.ids[a]));
                let agree = match (hx, hy) {
                    (Some(p), Some(q)) => p == -q,
                    (None, None) => true,
                    _ => false,
                };
                let r = run.entry((a, b, e)).or_insert(0u64);
                if agree {
                    *r = 0;
                } else {
                    *r += 1;
                    mismatched_ticks += 1;
                    longest = longest.max(*r);
                }
            }
        }
    }
    let r = sim.report();
    println!("{r}");
    let dropped: u64 = r.estimators.iter().map(|e| e.link_faults.dropped).sum();
    let retries: u64 = r.estimators.iter().map(|e| e.guard.retries).sum();
    println!("dropped {dropped}, retries {retries}, edge-ticks with H_ij ≠ −H_ji: {mismatched_ticks}, longest run {longest} ticks");
    assert!(dropped > 100, "the scenario really loses messages");
    assert!(retries > 0);
    // Each failed attempt (request or reply lost: ≈ 19 %) costs a 10-tick retry, so
    // runs are short and rare: a few consecutive losses at worst.
    let edge_ticks = (v.scenario.time.ticks() * v.graph.edges().len() as u64 * 2) as f64;
    assert!(
        (mismatched_ticks as f64) < 0.05 * edge_ticks,
        "{mismatched_ticks} of {edge_ticks} edge-ticks"
    );
    assert!(
        longest <= 100,
        "ends disagreed for {longest} ticks in a row"
    );
    common::assert_funnel_held(&r);
    for e in &r.estimators {
        assert!(
            e.steady_error.is_some_and(|x| x <= e.steady_bound),
            "{}",
            e.estimator
        );
    }
}

#[test]
fn the_timeline_state_of_a_battery_follows_its_applied_kill_and_restart() {
    // What a supervised rejoin consults: a scenario kill while the battery was out
    // after a crash must stand.
    let v = common::load("fault-kill-restart");
    let mut plant = bess_plant::Plant::new(&v);
    let i = v.index_of(2).expect("battery 2");
    let (mut changes, mut restarted) = (Vec::new(), Vec::new());
    let tick_at = |h: f64| (h / v.scenario.time.step).round() as u64;
    plant.events_at(tick_at(0.5) - 1, &mut changes, &mut restarted);
    assert_eq!(plant.timeline_state(i), (false, false));
    plant.events_at(tick_at(0.5), &mut changes, &mut restarted);
    assert_eq!(plant.timeline_state(i), (true, false), "killed at 0.5 h");
    assert_eq!(
        plant.timeline_state(0),
        (false, false),
        "battery 1 untouched"
    );
    plant.events_at(tick_at(1.0), &mut changes, &mut restarted);
    assert_eq!(
        plant.timeline_state(i),
        (false, false),
        "restarted at 1.0 h"
    );
}
