//! The certified edge-model protocol (`protocol = "certified"`, agent/src/certified.rs):
//! its proof checked tick by tick in-process, its cost against the exchange
//! protocol and the continuous law on the same Case 1, its validation, and the
//! multi-process lockstep run bit-identical to `sim`.

mod common;

use bess_agent::Estimator;
use bess_hil::Sim;
use common::{text, Scratch};

/// What [`sim_checking_the_proof`] saw.
struct Checked {
    report: bess_hil::Report,
    /// Largest certificate, largest true |δ|/ρ, over the edge-ticks where both
    /// ends held the same certified state.
    c_max: f64,
    ratio_max: f64,
    checked: u64,
    /// Edge-ticks where the two ends' states differed, and the longest run of them
    /// on one edge and estimator.
    mismatched: u64,
    longest_mismatch: u64,
}

/// Runs `sim` on `v`, checking at every tick and on every edge and estimator the
/// facts the proof rests on: both ends computed the same certificate and
/// opposite terms (common knowledge; with `lossless`, at every tick, otherwise
/// the stretches where they differ are counted), and where they agree the
/// certificate bounds the true disagreement of the two estimates, |δ|/ρ ≤ C.
fn sim_checking_the_proof(v: &bess_config::ValidScenario, lossless: bool) -> Checked {
    let mut sim = Sim::new(v);
    let (mut c_max, mut ratio_max, mut checked) = (0.0f64, 0.0f64, 0u64);
    let (mut mismatched, mut longest) = (0u64, 0u64);
    let mut runs = std::collections::HashMap::new();
    let mut tick = 0u64;
    while !sim.done() {
        sim.step();
        let time = tick as f64 * v.scenario.time.step;
        for &(a, b) in v.graph.edges() {
            let (Some(x), Some(y)) = (
                sim.agents[a].as_ref().map(|d| d.agent()),
                sim.agents[b].as_ref().map(|d| d.agent()),
            ) else {
                continue;
            };
            for e in Estimator::BOTH {
                let link =
                    |agent: &bess_agent::Agent, peer: u32| agent.estimator(e).edge(peer).cloned();
                let (Some(lx), Some(ly)) = (link(x, v.ids[b]), link(y, v.ids[a])) else {
                    continue;
                };
                let (cx, cy) = (lx.certified(), ly.certified());
                let same = cx.certificate().map(f64::to_bits) == cy.certificate().map(f64::to_bits)
                    && lx.coupling() == -ly.coupling();
                let run = runs.entry((a, b, e)).or_insert(0u64);
                if !same {
                    assert!(
                        !lossless,
                        "tick {tick}, edge {}–{}, {e:?}: the two ends differ: C {:?} vs {:?}, H {} vs {}",
                        v.ids[a],
                        v.ids[b],
                        cx.certificate(),
                        cy.certificate(),
                        lx.coupling(),
                        -ly.coupling()
                    );
                    *run += 1;
                    mismatched += 1;
                    longest = longest.max(*run);
                    continue;
                }
                *run = 0;
                let Some(c) = cx.certificate() else { continue };
                let (Some(f), Some(xa), Some(xb)) = (
                    lx.funnel(),
                    x.estimator(e).last_estimate(),
                    y.estimator(e).last_estimate(),
                ) else {
                    continue;
                };
                let ratio = (xa - xb).abs() / f.rho(time);
                assert!(
                    ratio <= c * (1.0 + 1e-12),
                    "tick {tick}, edge {}–{}, {e:?}: true |δ|/ρ = {ratio} > C = {c}",
                    v.ids[a],
                    v.ids[b]
                );
                c_max = c_max.max(c);
                ratio_max = ratio_max.max(ratio);
                checked += 1;
            }
        }
        tick += 1;
    }
    Checked {
        report: sim.report(),
        c_max,
        ratio_max,
        checked,
        mismatched,
        longest_mismatch: longest,
    }
}

#[test]
fn certified_case1_proves_the_funnel_at_every_tick_with_a_tenth_of_the_messages() {
    let v = common::load("case1-certified");
    let Checked {
        report: r,
        c_max,
        ratio_max,
        checked,
        ..
    } = sim_checking_the_proof(&v, true);
    println!("{r}");
    println!("max C {c_max:.4}, max true |δ|/ρ {ratio_max:.4}, {checked} edge-ticks checked");
    // 3 edges × 2 estimators × (90 000 − 1) paired ticks.
    assert_eq!(checked, 6 * 89_999);
    assert!(c_max < 1.0 && ratio_max <= c_max);
    assert!(r.certified);
    for e in &r.estimators {
        let g = &e.guard;
        assert_eq!(
            (g.certificate_failures, g.prediction_misses, g.resyncs),
            (0, 0, 0),
            "{}",
            e.estimator
        );
        assert!(!e.funnel_reached_one);
        // The report's per-edge bound on C: below 1, and above the true ratio.
        for x in &e.edges {
            let c = x.certificate_max.expect("a certificate bound per edge");
            assert!(
                c < 1.0 && c >= x.funnel_ratio_max && x.certificate_failures == 0,
                "{} {:?}: C ≤ {c}, true {}",
                e.estimator,
                x.edge,
                x.funnel_ratio_max
            );
        }
        // No Zeno behaviour: the shortest gap on any directed edge is well over a tick.
        let min_ticks = e.min_inter_event_ticks.unwrap_or(0);
        assert!(
            min_ticks >= 5,
            "{}: min inter-event {min_ticks} ticks",
            e.estimator
        );
        assert!(e.steady_error_over_bound.is_some_and(|x| x < 1.0));
    }

    // The same Case 1 under the exchange protocol and under the continuous law.
    let exchange = bess_hil::sim::simulate(&common::load("case1-event"), |_, _| {});
    let continuous = bess_hil::sim::simulate(
        &common::load_with("case1-event", |s| {
            s.trigger.mode = bess_config::TriggerMode::Continuous;
            s.trigger.protocol = None;
        }),
        |_, _| {},
    );
    for ((c, x), k) in r
        .estimators
        .iter()
        .zip(&exchange.estimators)
        .zip(&continuous.estimators)
    {
        let share = c.events_total as f64 / x.events_total as f64;
        let steady = c.steady_error.unwrap_or(f64::NAN) / k.steady_error.unwrap_or(f64::NAN);
        println!(
            "{}: certified {} messages vs exchange {} ({share:.3}×); steady error {steady:.3}× the continuous law's",
            c.estimator, c.events_total, x.events_total
        );
        assert!(share < 0.25, "{}: {share}", c.estimator);
        assert!(steady < 1.1, "{}: {steady}", c.estimator);
    }
    let total = |r: &bess_hil::Report| r.estimators.iter().map(|e| e.events_total).sum::<u64>();
    let share = total(&r) as f64 / total(&exchange) as f64;
    assert!(
        share < 0.15,
        "all messages: {share:.3}× the exchange protocol's"
    );
}

#[test]
fn a_certificate_that_fails_is_reported_by_both_ends_at_once() {
    // A funnel too narrow for the initial disagreement of the SoC estimates: the
    // first pairing cannot be certified, both ends restart it around C.
    let v = common::load_with("case1-certified", |s| {
        s.time.horizon = 0.2;
        s.estimator.soc.rho0 = 0.2;
        s.estimator.soc.rho_inf = 0.002;
        s.batteries[1].soc0 = 0.9;
        s.batteries[0].soc0 = 0.9 - 0.19999;
    });
    let r = sim_checking_the_proof(&v, true).report;
    let soc = &r.estimators[1];
    println!("{r}");
    assert!(
        soc.guard.certificate_failures >= 1 && soc.guard.funnel_restarts >= 1,
        "{:?}",
        soc.guard
    );
    assert!(r
        .to_string()
        .contains("certificate           NOT proven everywhere"));
}

/// Lossy links (10 % dropped, 2 % duplicated, no delay): a lost update or
/// acknowledgement makes the edge uncertified, both ends know it within a few
/// ticks (the sender misses the acknowledgement two ticks after sending, its reset
/// reaches the peer the tick after), the report says how long, and the edge
/// recovers: the funnel holds and the steady error stays within its bound.
#[test]
fn a_lost_update_makes_the_edge_uncertified_briefly_and_it_recovers() {
    let lossy = |protocol| {
        common::load_with("fault-lossy-links", |s| {
            s.trigger.protocol = Some(protocol);
            if protocol == bess_config::Protocol::Certified {
                s.trigger.power = Default::default();
                s.trigger.soc = Default::default();
            }
            for f in &mut s.link_faults {
                f.jitter_ticks = 0;
            }
        })
    };
    let v = lossy(bess_config::Protocol::Certified);
    let c = sim_checking_the_proof(&v, false);
    let exchange = bess_hil::sim::simulate(&lossy(bess_config::Protocol::Exchange), |_, _| {});
    println!("{}", c.report);
    println!(
        "mismatched edge-ticks {} of {}, longest {}",
        c.mismatched,
        c.mismatched + c.checked,
        c.longest_mismatch
    );
    assert!(c.c_max < 1.0 && c.ratio_max <= c.c_max);
    assert!(
        c.longest_mismatch <= 6,
        "longest mismatch {}",
        c.longest_mismatch
    );
    assert!((c.mismatched as f64) < 0.01 * c.checked as f64);
    common::assert_funnel_held(&c.report);
    for (e, x) in c.report.estimators.iter().zip(&exchange.estimators) {
        let g = &e.guard;
        assert!(g.resyncs > 0 && g.uncertified_ticks >= g.resyncs, "{g:?}");
        assert!(g.uncertified_max_ticks <= 10, "{g:?}");
        assert!(e.link_faults.dropped > 0);
        assert!(e.steady_error_over_bound.is_some_and(|x| x < 1.0));
        println!(
            "{}: certified with acknowledgements {} messages vs exchange {} ({:.2}×)",
            e.estimator,
            e.events_total,
            x.events_total,
            e.events_total as f64 / x.events_total as f64
        );
    }
    assert!(c.report.to_string().contains("edge-ticks uncertified"));
}

#[test]
fn certified_validation_names_the_field_the_value_and_why() {
    let bad = |change: &dyn Fn(&mut bess_config::Scenario)| -> String {
        let text =
            std::fs::read_to_string(common::scenario_path("case1-certified")).expect("scenario");
        let mut s = bess_config::parse(&text, "case1-certified.toml").expect("parses");
        change(&mut s);
        match bess_config::validate(s, "case1-certified.toml") {
            Ok(_) => String::new(),
            Err(e) => e.to_string(),
        }
    };
    let msg = bad(&|s| s.trigger.power.c0 = Some(4.0));
    assert!(
        msg.contains("trigger.power.c0") && msg.contains("not used by protocol"),
        "{msg}"
    );
    let msg = bad(&|s| s.trigger.power.prediction_bound = Some(1e-3));
    assert!(
        msg.contains("trigger.power.prediction_bound") && msg.contains("leaves no margin"),
        "{msg}"
    );
    let msg = bad(&|s| s.trigger.soc.sigma0 = Some(0.6));
    assert!(
        msg.contains("trigger.soc.sigma0") && msg.contains("0.5"),
        "{msg}"
    );
    let msg = bad(&|s| s.trigger.mode = bess_config::TriggerMode::Continuous);
    assert!(
        msg.contains("trigger.protocol") && msg.contains("only used by mode"),
        "{msg}"
    );
    // A load too sharp for the step: the derived b = dt²·sup|D̈| leaves no margin.
    let msg = bad(&|s| {
        s.batteries[0].load.push(bess_config::LoadTerm::SmoothStep {
            height: 0.02,
            at: 3.0,
            width: 0.001,
        })
    });
    assert!(
        msg.contains("trigger.power.prediction_bound")
            && msg.contains("derived from the load terms"),
        "{msg}"
    );
    assert!(bad(&|_| {}).is_empty());
}

#[test]
fn lockstep_certified_case1_is_bit_identical_to_sim() {
    common::ensure_built();
    let dir = Scratch::new("lockcert");
    let out = common::bess_hil(&[
        "run",
        "case1-certified",
        "--mode",
        "lockstep",
        "--run-id",
        "lockcert",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(text(&out.stdout).contains("funnel proven on every edge"));
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("a readable log");
    let got = common::logged_setpoints(&log);
    assert_eq!(got.len(), 4 * 90_000);
    common::assert_setpoints_identical(
        &got,
        &common::sim_setpoints(&common::load("case1-certified")),
    );
    // The recorded run re-executes bit for bit from its log (updates included).
    let verify = common::bess_hil(&[
        "replay",
        "verify",
        dir.join("run.mcap").to_str().unwrap_or(""),
    ]);
    assert!(
        verify.status.success(),
        "{}{}",
        text(&verify.stdout),
        text(&verify.stderr)
    );
}
