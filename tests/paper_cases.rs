//! One test per paper case (Section VI), asserting the paper's claims from the
//! report of a deterministic in-process run of the shipped scenario file.

mod common;

use bess_agent::Estimator::Power;
use bess_config::AllocationRule;
use bess_hil::report::EstimatorReport;
use bess_hil::Report;
use common::{assert_funnel_held, load, load_with, run};

/// Eq. (11)/(18): steady-state error within Diam(G)·ρ∞/2, with a real window.
fn assert_steady_within_bound(r: &Report) {
    for e in &r.estimators {
        let err = e
            .steady_error
            .unwrap_or_else(|| panic!("{} {}: no steady window", r.scenario, e.estimator));
        assert!(
            e.steady_window_ticks > 1000,
            "{} {}: steady window too short",
            r.scenario,
            e.estimator
        );
        assert!(
            err <= e.steady_bound,
            "{} {}: steady error {err} above the bound {}",
            r.scenario,
            e.estimator,
            e.steady_bound
        );
        let ratio = e.steady_error_over_bound.unwrap_or(f64::INFINITY);
        assert!(
            ratio < 1.0,
            "{} {}: error/bound of some component {ratio}",
            r.scenario,
            e.estimator
        );
    }
}

/// Zeno-freedom in discrete time: on no directed edge are two decisions fewer
/// than `ticks` ticks apart (2: never on consecutive ticks).
fn assert_min_gap_ticks(r: &Report, e: &bess_hil::report::EstimatorReport, ticks: u64) {
    let min_ticks = e.min_inter_event_ticks.unwrap_or(0);
    assert!(
        min_ticks >= ticks,
        "{} {}: shortest gap {min_ticks} ticks",
        r.scenario,
        e.estimator
    );
}

/// Zeno-freedom. Eq. (10) (Phase D, eq. 16–17): events are separated by at least
/// the lower bound √c0/h̄ with the h̄ actually observed. The certified protocol has
/// no such bound (at most one update per directed edge and tick, by construction):
/// its shortest gap is measured, and must stay well above one tick. Both: far from
/// firing every tick on average.
fn assert_zeno_free(r: &Report, ticks: u64, c0: Option<f64>) {
    for e in &r.estimators {
        let min_s = e.min_inter_event_time_s.expect("events happened");
        match c0 {
            Some(c0) => {
                let bound_s = c0.sqrt() / e.h_tilde_rate_max * 3600.0;
                assert!(
                    min_s >= bound_s,
                    "{} {}: gap {min_s} s below eq. (17) bound {bound_s} s",
                    r.scenario,
                    e.estimator
                );
                // With the h̄ observed, the bound can be below one tick (Case 1:
                // 0.23 s against 0.36 s per tick), and chattering raises h̄ and so
                // lowers it: it alone cannot catch an edge firing every tick.
                assert_min_gap_ticks(r, e, 2);
            }
            None => {
                assert!(r.certified);
                assert_min_gap_ticks(r, e, 5);
            }
        }
        for d in &e.events {
            let mean_gap_ticks = ticks as f64 / d.events as f64;
            assert!(
                mean_gap_ticks >= 4.0,
                "{} {} {}→{}: {} events in {ticks} ticks (mean gap {mean_gap_ticks:.2} ticks)",
                r.scenario,
                e.estimator,
                d.from,
                d.to,
                d.events
            );
        }
    }
}

fn power(r: &Report) -> &EstimatorReport {
    r.estimator(Power)
}

/// Spread of the times the batteries on the bus reach a1 without cooperation
/// (P_i = D_i). A battery that never reaches it within the horizon counts as
/// reaching it at the horizon, so this is a lower bound on the true spread.
fn no_cooperation_spread(name: &str) -> f64 {
    let v = load_with(name, |s| s.allocation.rule = AllocationRule::Local);
    let r = run(&v);
    let horizon = v.scenario.time.horizon;
    let times: Vec<f64> = r
        .depletion
        .floor_times_h
        .iter()
        .enumerate()
        .filter(|(i, _)| r.depletion.final_soc[*i] < 0.3) // on the bus (isolated ones keep charge)
        .map(|(_, t)| t.unwrap_or(horizon))
        .collect();
    let max = times.iter().copied().fold(f64::MIN, f64::max);
    let min = times.iter().copied().fold(f64::MAX, f64::min);
    max - min
}

#[test]
fn case1_event_trigger_meets_every_claim() {
    let v = load("case1-event");
    let r = run(&v);
    println!("{r}");
    assert_funnel_held(&r);
    assert_steady_within_bound(&r);
    assert_zeno_free(&r, v.scenario.time.ticks(), v.scenario.trigger.power.c0);
    // Intermittent: far fewer messages than continuous exchange (one per tick per directed edge).
    for e in &r.estimators {
        assert!(
            e.messages_on_wire * 4 < 6 * v.scenario.time.ticks(),
            "{}: {} messages",
            e.estimator,
            e.messages_on_wire
        );
    }
    // Supply–demand balance before the knee (Proposition 1).
    let sd = &r.supply_demand;
    assert!(sd.knee_h.is_some(), "E_a never reached a1");
    assert!(
        sd.relative_imbalance_before_knee < 5e-3,
        "imbalance {}",
        sd.relative_imbalance_before_knee
    );
    // Simultaneous depletion against the no-cooperation baseline (P_i = D_i).
    let spread = r.depletion.floor_time_spread_h.expect("all reach a1");
    let base_spread = no_cooperation_spread("case1-event");
    println!("depletion spread {spread:.3} h vs {base_spread:.3} h without cooperation");
    assert!(
        spread < 0.25 * base_spread,
        "{spread} h vs baseline {base_spread} h"
    );
}

#[test]
fn case2_baseline_tracks_power_worse_than_case1() {
    let case1 = run(&load("case1-event"));
    let r = run(&load("case2-baseline"));
    println!("{r}");
    assert_eq!(r.non_finite_values, 0);
    let (p1, p2) = (power(&case1), power(&r));
    println!(
        "power steady error: case 1 {:?}, baseline {:?}",
        p1.steady_error, p2.steady_error
    );
    assert!(p2.steady_error.unwrap_or(f64::INFINITY) > 3.0 * p1.steady_error.unwrap_or(0.0));
    // "there is always a significant deviation between supply and demand"
    assert!(
        r.supply_demand.relative_imbalance_before_knee
            > 10.0 * case1.supply_demand.relative_imbalance_before_knee
    );
}

#[test]
fn case3_plug_and_play_rejoins_inside_a_restarted_funnel() {
    let r = run(&load("case3-plug-and-play"));
    println!("{r}");
    assert_funnel_held(&r);
    assert_steady_within_bound(&r);
    for e in &r.estimators {
        // Edge 1–2 restarts once, at the rejoin at 3 h.
        assert_eq!(e.guard.funnel_restarts, 1, "{}", e.estimator);
    }
    // The remaining part keeps the supply–demand balance and depletes together.
    assert!(r.supply_demand.relative_imbalance_before_knee < 0.02);
    let spread = r
        .depletion
        .floor_time_spread_h
        .expect("the connected batteries reach a1");
    let base = no_cooperation_spread("case3-plug-and-play");
    println!("depletion spread {spread:.3} h vs {base:.3} h without cooperation");
    assert!(spread < 0.25 * base);
    // Battery 1 is isolated at the end and keeps its charge.
    assert!(r.depletion.final_soc[0] > 0.3);
}

#[test]
fn case4_twelve_batteries_scale() {
    let v = load("case4-12-bess");
    let r = run(&v);
    println!("{r}");
    assert_eq!(r.batteries, 12);
    assert_funnel_held(&r);
    assert_steady_within_bound(&r);
    assert_zeno_free(&r, v.scenario.time.ticks(), v.scenario.trigger.power.c0);
    assert!(r.supply_demand.relative_imbalance_before_knee < 5e-3);
    let spread = r.depletion.floor_time_spread_h.expect("all reach a1");
    let base = no_cooperation_spread("case4-12-bess");
    println!("depletion spread {spread:.3} h vs {base:.3} h without cooperation");
    assert!(spread < 0.25 * base);
}

#[test]
fn case5_stable_self_trigger_holds_the_funnel() {
    let r = run(&load("case5-self-trigger"));
    println!("{r}");
    assert_funnel_held(&r);
    // Eq. (19) schedules each next event at least a tick ahead; the stable
    // variant's hold keeps events further apart than that.
    for e in &r.estimators {
        assert_min_gap_ticks(&r, e, 2);
    }
    assert_steady_within_bound(&r);
    assert!(r.supply_demand.relative_imbalance_before_knee < 5e-3);
}

#[test]
fn case5_paper_self_trigger_reports_the_violation_instead_of_nan() {
    let r = run(&load("case5-self-trigger-paper"));
    println!("{r}");
    assert_eq!(r.non_finite_values, 0, "a violation must never become NaN");
    for e in &r.estimators {
        assert!(
            e.funnel_reached_one,
            "{}: expected the paper's h̄ to leave the funnel",
            e.estimator
        );
        assert!(
            e.guard.funnel_violations > 0,
            "{}: violation not reported by the agents",
            e.estimator
        );
    }
}

#[test]
fn usable_energy_rule_reaches_the_floor_together() {
    let pcal = run(&load("case1-event"));
    let r = run(&load_with("case1-event", |s| {
        s.allocation.rule = AllocationRule::UsableEnergy
    }));
    let soc = &r.depletion.final_soc;
    let spread = r.depletion.final_soc_spread;
    println!(
        "usable_energy: final SoC {soc:?}, spread {spread:e}; Pcal spread {:e}",
        pcal.depletion.final_soc_spread
    );
    assert!(spread < 1e-6, "final SoC spread {spread}");
    assert!(pcal.depletion.final_soc_spread > 1e-3);
    let t = r.depletion.floor_time_spread_h.expect("all at the floor");
    assert!(t < 0.1 * pcal.depletion.floor_time_spread_h.unwrap_or(f64::INFINITY));
    // With Pcal the SoC ratios stay frozen near E_1(0)/E_4(0) = 1.2.
    let ratio = pcal.depletion.final_soc[0] / pcal.depletion.final_soc[3];
    assert!((1.1..1.25).contains(&ratio), "ratio {ratio}");
}

#[test]
fn time_triggered_modes_hold_the_funnel_and_send_on_schedule() {
    use bess_config::TriggerMode;
    let cont = load_with("default", |s| s.trigger.mode = TriggerMode::Continuous);
    let r = run(&cont);
    assert_funnel_held(&r);
    let ticks = cont.scenario.time.ticks();
    for e in &r.estimators {
        assert!(
            e.events
                .iter()
                .all(|d| d.events == ticks && d.messages_on_wire == ticks),
            "{}: one sample per tick per directed edge",
            e.estimator
        );
        assert_eq!(
            e.bytes_on_wire,
            e.messages_on_wire * 104,
            "104-byte samples"
        );
    }
    let per = load_with("default", |s| {
        s.trigger.mode = TriggerMode::Periodic;
        s.trigger.period = Some(3e-4);
    });
    let r = run(&per);
    assert_funnel_held(&r);
    for e in &r.estimators {
        assert!(
            e.events.iter().all(|d| d.events == ticks.div_ceil(3)),
            "{}",
            e.estimator
        );
        assert_eq!(e.min_inter_event_ticks, Some(3));
    }
}

#[test]
fn runs_are_deterministic() {
    let v = load("default");
    let a = run(&v);
    let b = run(&v);
    assert_eq!(
        serde_json::to_string(&a).ok(),
        serde_json::to_string(&b).ok()
    );
}
