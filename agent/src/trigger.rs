//! Trigger rules: the event trigger (eq. 10), the self trigger (eq. 19) with the
//! paper's and the `stable` hold-interval rule, and the node trigger of the
//! Qian2023 stand-in. Pure functions; the edge state machine in `edge.rs`
//! decides when to evaluate them.

use crate::funnel::coupling_slope;

/// `c0 + c1·e^{−α s}`, the right-hand side of eq. (10) and (19). `s` is the time
/// since the edge's funnel start, so a restarted edge gets the same generous
/// threshold as an edge at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Threshold {
    pub c0: f64,
    pub c1: f64,
    pub alpha: f64,
}

impl Threshold {
    pub fn at(&self, s: f64) -> f64 {
        self.c0 + self.c1 * (-self.alpha * s).exp()
    }
}

/// The event trigger of one directed edge and one estimator, eq. (10):
/// fire when the measurement error `h̃ = h(t_k) − h(t)` satisfies `h̃² ≥ c0 + c1e^{−αs}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeTrigger {
    pub threshold: Threshold,
}

impl EdgeTrigger {
    /// Eq. (10): `held` is the term in use, `monitored` the term recomputed now.
    pub fn fires(&self, held: f64, monitored: f64, s: f64) -> bool {
        let err = held - monitored;
        err * err >= self.threshold.at(s)
    }
}

/// Hold interval of the self trigger, eq. (19): the smallest τ > 0 with
/// `τ²·h̄² ≥ c0 + c1·e^{−α(s+τ)}`, where `s` is the time of the last exchange
/// (since the funnel start). Solved by bisection on the increasing function
/// `τ²h̄² − threshold(s+τ)`.
pub fn self_trigger_interval(threshold: &Threshold, h_bar: f64, s: f64) -> f64 {
    let f = |tau: f64| tau * tau * h_bar * h_bar - threshold.at(s + tau);
    let mut hi = threshold.at(s).sqrt() / h_bar; // f(hi) ≥ 0 since the threshold decreases
    let mut lo = 0.0;
    if !(hi.is_finite() && hi > 0.0) {
        return hi.max(0.0);
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if f(mid) >= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The `stable` cap on the self-trigger hold interval: a zero-order hold of the
/// coupling term over τ keeps the linearised consensus stable only if
/// `τ·k·λmax(L)·J′(ξ̄) < 2ρ(t)²`. Returns that limit times `safety` (< 1).
pub fn stable_hold_limit(k: f64, lambda_max: f64, xi_bar: f64, rho: f64, safety: f64) -> f64 {
    safety * 2.0 * rho * rho / (k * lambda_max * coupling_slope(xi_bar.min(0.999_999)))
}

/// Node trigger of the Qian2023 stand-in: broadcast when the estimate drifted from
/// the last broadcast value by `(x̄_i − x_i)² ≥ c0 + c1e^{−αt}`.
pub fn node_fires(threshold: &Threshold, last_broadcast: f64, estimate: f64, t: f64) -> bool {
    let d = last_broadcast - estimate;
    d * d >= threshold.at(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TH: Threshold = Threshold {
        c0: 4.0,
        c1: 20.0,
        alpha: 1.0,
    };

    #[test]
    fn threshold_decays_to_c0() {
        assert_eq!(TH.at(0.0), 24.0);
        assert!((TH.at(100.0) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn event_trigger_fires_exactly_at_threshold() {
        let t = EdgeTrigger { threshold: TH };
        let s = 50.0; // threshold ≈ 4 ⇒ |h̃| ≥ 2
        assert!(!t.fires(10.0, 8.01, s));
        assert!(t.fires(10.0, 7.99, s));
        assert!(t.fires(-3.0, -0.5, s)); // sign-agnostic
    }

    #[test]
    fn self_interval_solves_eq_19() {
        for &(h_bar, s) in &[(100.0, 0.0), (1000.0, 0.5), (37.0, 3.0)] {
            let tau = self_trigger_interval(&TH, h_bar, s);
            let lhs = tau * tau * h_bar * h_bar;
            assert!(
                (lhs - TH.at(s + tau)).abs() < 1e-9 * lhs,
                "residual at h̄={h_bar}"
            );
            // Smallest root: slightly less does not satisfy it.
            let t2 = tau * (1.0 - 1e-6);
            assert!(t2 * t2 * h_bar * h_bar < TH.at(s + t2));
        }
    }

    #[test]
    fn stable_limit_shrinks_with_xi_and_grows_with_rho() {
        let a = stable_hold_limit(0.01, 3.414, 0.0, 0.004, 1.0);
        assert!((a - 2.0 * 0.004 * 0.004 / (0.01 * 3.414)).abs() < 1e-15);
        assert!(stable_hold_limit(0.01, 3.414, 0.8, 0.004, 1.0) < a);
        assert!(stable_hold_limit(0.01, 3.414, 0.0, 0.008, 1.0) > a);
    }

    #[test]
    fn node_trigger() {
        let th = Threshold {
            c0: 1e-6,
            c1: 0.0,
            alpha: 1.0,
        };
        assert!(!node_fires(&th, 0.5, 0.5009, 0.0));
        assert!(node_fires(&th, 0.5, 0.5011, 0.0));
    }
}
