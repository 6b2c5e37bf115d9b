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
            .map(|a| a.estimator(e).state())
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
