//! Property tests over random connected graphs (up to 12 batteries) and random
//! load terms, with the reference parameters: no NaN ever, the funnel is never
//! left, and the average tracking stays exact (Σ_i z_i = 0, which holds only if
//! both ends of every edge always apply exactly opposite terms: Σ_ij H_ij = 0).

use bess_agent::Estimator;
use bess_config::*;
use bess_hil::Sim;
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Case {
    n: usize,
    edges: Vec<(usize, usize)>,
    soc0: Vec<f64>,
    loads: Vec<Vec<LoadTerm>>,
    mode: TriggerMode,
}

fn load_terms() -> impl Strategy<Value = Vec<LoadTerm>> {
    (
        0.05f64..0.15,
        0.0f64..0.3,
        0.6f64..1.5,
        0.0f64..6.3,
        0.0f64..0.1,
        0.15f64..0.3,
        -0.2f64..0.2,
        0.05f64..0.4,
    )
        .prop_map(|(base, osc, period, phase, ripple, rperiod, step, at)| {
            vec![
                LoadTerm::Constant { value: base },
                LoadTerm::Sine {
                    amplitude: osc * base,
                    period,
                    phase,
                },
                LoadTerm::Sine {
                    amplitude: ripple * base,
                    period: rperiod,
                    phase: 0.0,
                },
                LoadTerm::SmoothStep {
                    height: step * base,
                    at,
                    width: 0.06,
                },
            ]
        })
}

fn case() -> impl Strategy<Value = Case> {
    (2usize..=12)
        .prop_flat_map(|n| {
            let parents: Vec<_> = (1..n).map(|i| 0..i).collect();
            let extra = proptest::collection::vec((0..n, 0..n), 0..n);
            (
                Just(n),
                parents,
                extra,
                proptest::collection::vec(0.6f64..0.95, n),
                proptest::collection::vec(load_terms(), n),
                prop_oneof![
                    Just(TriggerMode::Event),
                    Just(TriggerMode::SelfTriggered),
                    Just(TriggerMode::Continuous)
                ],
            )
        })
        .prop_map(|(n, parents, extra, soc0, loads, mode)| {
            let mut edges: Vec<(usize, usize)> = parents
                .iter()
                .enumerate()
                .map(|(i, &p)| (p, i + 1))
                .collect();
            for (a, b) in extra {
                let e = (a.min(b), a.max(b));
                if a != b && !edges.contains(&e) {
                    edges.push(e);
                }
            }
            Case {
                n,
                edges,
                soc0,
                loads,
                mode,
            }
        })
}

fn scenario(c: &Case) -> Scenario {
    let load0: Vec<f64> = c
        .loads
        .iter()
        .map(|l| LoadProfile::new(l).value(0.0))
        .collect();
    let worst = |x: &[f64]| {
        c.edges
            .iter()
            .map(|&(a, b)| (x[a] - x[b]).abs())
            .fold(0.0, f64::max)
    };
    let est = |rho0: f64, rho_inf: f64, k: f64| EstimatorParams {
        k,
        k_r: 5.0,
        rho0,
        rho_inf,
        lambda: 2.0,
    };
    let trig = |h_bar: Option<f64>| TriggerParams {
        c0: 4.0,
        c1: 20.0,
        alpha: 1.0,
        h_bar,
    };
    let self_mode = c.mode == TriggerMode::SelfTriggered;
    let mut s = Scenario {
        name: "property".into(),
        description: String::new(),
        seed: 0,
        time: TimeConfig {
            unit: TimeUnit::Hours,
            horizon: 0.5,
            step: 1e-4,
            tick_rate_hz: 1000.0,
        },
        soc_floor: 0.1,
        batteries: (0..c.n)
            .map(|i| Battery {
                id: i as u32 + 1,
                soc0: c.soc0[i],
                time_scale: 1.0,
                capacity_kwh: None,
                load: c.loads[i].clone(),
            })
            .collect(),
        graph: GraphConfig {
            edges: c
                .edges
                .iter()
                .map(|&(a, b)| [a as u32 + 1, b as u32 + 1])
                .collect(),
        },
        estimator: Estimators {
            power: est(0.15f64.max(1.5 * worst(&load0)), 0.004, 0.01),
            soc: est(0.10f64.max(1.5 * worst(&c.soc0)), 0.002, 0.003),
        },
        trigger: TriggerConfig {
            mode: c.mode,
            period: None,
            peer_model: None,
            rule: self_mode.then_some(SelfRule::Stable),
            xi_bar: None,
            leader: None,
            power: trig(self_mode.then_some(1000.0)),
            soc: trig(self_mode.then_some(1000.0)),
        },
        allocation: AllocationConfig::default(),
        events: Vec::new(),
        link_faults: Vec::new(),
        realtime: Default::default(),
    };
    // Dense random graphs have λmax up to 12: stay at half the stability limit.
    let lambda_max = Graph::new(c.n, &c.edges).laplacian_max_eigenvalue();
    s.time.step = s.time.step.min(0.5 * step_limit(&s, lambda_max));
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn funnel_holds_no_nan_and_tracking_stays_exact(c in case()) {
        let v = validate(scenario(&c), "property").map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut sim = Sim::new(&v);
        while !sim.done() {
            sim.step();
        }
        let r = sim.report();
        prop_assert_eq!(r.non_finite_values, 0);
        for e in &r.estimators {
            prop_assert!(
                e.funnel_ratio_max < 1.0 || e.guard.funnel_violations > 0,
                "{} funnel left silently: {}", e.estimator, e.funnel_ratio_max
            );
            prop_assert!(e.funnel_ratio_max < 1.0, "{} funnel left: {}", e.estimator, e.funnel_ratio_max);
        }
        for est in Estimator::BOTH {
            let sum: f64 = sim.agents.iter().flatten().map(|a| a.estimator(est).state()).sum();
            prop_assert!(sum.abs() < 1e-9, "{:?}: Σ z_i = {} (Σ H_ij ≠ 0 somewhere)", est, sum);
        }
    }
}
