//! The estimators (`[estimator.power]`, `[estimator.soc]`): gains and funnel of
//! eq. (5), Theorem 1's `k_r > λ`, and ρ0 above every edge's initial disagreement.

use super::topology::Topology;
use super::Problems;
use crate::load::LoadProfile;
use crate::schema::{Estimators, EventAction, LoadTerm, Scenario};

/// Gains and funnel parameters are finite and positive, ρ0 > ρ∞ and k_r > λ.
pub(super) fn check_estimators(p: &mut Problems, estimator: &Estimators) {
    for (name, e) in [("power", &estimator.power), ("soc", &estimator.soc)] {
        let f = |x: &str| format!("estimator.{name}.{x}");
        p.finite_positive(&f("k"), e.k);
        p.finite_positive(&f("k_r"), e.k_r);
        p.finite_positive(&f("rho0"), e.rho0);
        p.finite_positive(&f("rho_inf"), e.rho_inf);
        p.finite_positive(&f("lambda"), e.lambda);
        if e.rho0 <= e.rho_inf {
            p.add(
                f("rho0"),
                e.rho0,
                format!("must exceed rho_inf = {}", e.rho_inf),
            );
        }
        if e.k_r <= e.lambda {
            p.add(
                f("k_r"),
                e.k_r,
                format!("Theorem 1 needs k_r > lambda, but lambda = {}", e.lambda),
            );
        }
    }
}

/// Which batteries (isolated or killed) and which edges (link down) the events at
/// t = 0 take out before the run starts.
fn out_at_start(s: &Scenario, topology: &Topology) -> (Vec<bool>, Vec<bool>) {
    let mut down0 = vec![false; topology.ids.len()];
    let mut link0 = vec![false; topology.edges.len()];
    for ev in s.events.iter().filter(|e| e.at == 0.0) {
        if let Some(i) = ev.battery.and_then(|id| topology.index_of(id)) {
            down0[i] = matches!(ev.action, EventAction::Isolate | EventAction::Kill);
        }
        if let Some([a, b]) = ev.link {
            if let Some(l) = topology.edge_between_ids(a, b) {
                link0[l] = matches!(ev.action, EventAction::LinkDown);
            }
        }
    }
    (down0, link0)
}

/// Initial disagreement vs ρ0, on edges active at t = 0 (events at t = 0 apply
/// first): ρ0 must exceed |E_i(0) − E_j(0)| (SoC) and |D_i(0) − D_j(0)| (power).
/// Skipped while a CSV load series is not loaded.
pub(super) fn check_initial_disagreement(p: &mut Problems, s: &Scenario, topology: &Topology) {
    let (down0, link0) = out_at_start(s, topology);
    let ids = &topology.ids;
    let loads_ready = s.batteries.iter().all(|b| {
        b.load
            .iter()
            .all(|t| !matches!(t, LoadTerm::Csv { points, .. } if points.len() < 2))
    });
    if !(s.batteries.len() == ids.len() && loads_ready) {
        return;
    }
    let loads: Vec<f64> = s
        .batteries
        .iter()
        .map(|b| LoadProfile::new(&b.load).value(0.0))
        .collect();
    for (l, &(a, b)) in topology.edges.iter().enumerate() {
        if down0[a] || down0[b] || link0[l] {
            continue;
        }
        let checks = [
            (
                "soc",
                s.estimator.soc.rho0,
                s.batteries[a].soc0,
                s.batteries[b].soc0,
                "E",
            ),
            ("power", s.estimator.power.rho0, loads[a], loads[b], "D"),
        ];
        for (name, rho0, xa, xb, sym) in checks {
            let delta = (xa - xb).abs();
            if rho0 <= delta {
                p.add(
                    format!("estimator.{name}.rho0"),
                    rho0,
                    format!(
                        "must exceed the initial disagreement |{sym}_{}(0) − {sym}_{}(0)| = {delta:.6} on edge {}–{}",
                        ids[a], ids[b], ids[a], ids[b]
                    ),
                );
            }
        }
    }
}
