//! Stability of the sampled consensus: the exchange delay of each trigger mode,
//! the delayed-consensus stability factor, and the largest stable integration step.

use super::triggers::{certified_apply_delay, certified_params, CertifiedParams};
use super::Problems;
use crate::schema::{EstimatorParams, Scenario, TriggerMode};

/// Stability factor of the delayed sampled consensus `δ_{n+1} = δ_n − a·δ_{n−d}`:
/// stable iff `a < 2·sin(π/(2(2d+1)))` (2 without delay, 1 for d = 1, 0.618 for d = 2).
pub fn delay_factor(delay_ticks: u32) -> f64 {
    2.0 * (std::f64::consts::PI / (2.0 * (2.0 * delay_ticks as f64 + 1.0))).sin()
}

/// Ticks between taking an estimate and using the term built from it: a sample sent at
/// k is applied at k + 1 (time-triggered and node modes); an exchange requested at k is
/// answered at k + 1 and applied at k + 2 (event and self modes).
pub fn exchange_delay_ticks(scenario: &Scenario) -> u32 {
    if scenario.certified() {
        // A one-way update sent at k is applied at k + D.
        return certified_apply_delay(scenario)
            .try_into()
            .unwrap_or(u32::MAX);
    }
    match scenario.trigger.mode {
        TriggerMode::Event | TriggerMode::SelfTriggered => 2,
        TriggerMode::Continuous | TriggerMode::Periodic | TriggerMode::Node => 1,
    }
}

/// Largest integration step for which the sampled consensus dynamics stay stable at
/// consensus: the gain per step, `a = step·k·λmax(L)·J′(ξ)/ρ∞²` with J′(0) = 1 for the
/// PPC estimators (`a = step·k·λmax(L)` for the linear `node` baseline), must stay
/// below [`delay_factor`] of the mode's [`exchange_delay_ticks`]. Larger |ξ| shrinks
/// the limit further by J′(ξ); the agent's funnel guard handles that at run time.
/// The certified protocol's barrier acts on ρ̃ ≥ (1 − 2σ(t))·ρ(t), so its limit uses
/// the smallest such width over the horizon in place of ρ∞.
pub fn step_limit(scenario: &Scenario, lambda_max: f64) -> f64 {
    if lambda_max <= 0.0 {
        return f64::INFINITY;
    }
    let factor = delay_factor(exchange_delay_ticks(scenario));
    let certified = certified_params(scenario);
    let per = |p: &EstimatorParams, e: usize| match (scenario.trigger.mode, &certified) {
        (TriggerMode::Node, _) => factor / (p.k * lambda_max),
        (_, Some(c)) => {
            let w = narrowest_certified_width(p, &c[e], scenario.time.horizon);
            factor * w * w / (p.k * lambda_max)
        }
        _ => factor * p.rho_inf * p.rho_inf / (p.k * lambda_max),
    };
    per(&scenario.estimator.power, 0).min(per(&scenario.estimator.soc, 1))
}

/// min over [0, horizon] of (1 − 2σ(t))·ρ(t), on a grid of 2 000 points (both
/// factors are smooth exponentials; the grid minimum is within 0.1 % of the true one
/// for any decay the validation accepts), and never above ρ∞·(1 − 2σ∞).
fn narrowest_certified_width(p: &EstimatorParams, c: &CertifiedParams, horizon: f64) -> f64 {
    let width = |t: f64| {
        (1.0 - 2.0 * c.sigma(t)) * ((p.rho0 - p.rho_inf) * (-p.lambda * t).exp() + p.rho_inf)
    };
    let n = 2000;
    (0..=n)
        .map(|i| width(horizon * i as f64 / n as f64))
        .fold((1.0 - 2.0 * c.sigma_inf) * p.rho_inf, f64::min)
}

/// `time.step` must stay below the stability `limit` ([`step_limit`] for the full
/// graph's `lambda_max`).
pub(super) fn check_step_limit(p: &mut Problems, s: &Scenario, lambda_max: f64, limit: f64) {
    if s.time.step >= limit {
        p.add(
            "time.step",
            s.time.step,
            format!(
                "exceeds the stability limit {limit:.3e} (f·ρ∞²/(k·λmax(L)) with λmax = {lambda_max:.4} and f = {:.3} for a {}-tick exchange delay)",
                delay_factor(exchange_delay_ticks(s)),
                exchange_delay_ticks(s)
            ),
        );
    }
}
