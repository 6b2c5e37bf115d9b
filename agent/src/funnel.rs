//! Prescribed-performance building blocks (Section III-B of the paper): the
//! performance function ρ(t), the error transform T, its Jacobian J_T, and the
//! coupling term h_ij of eq. (9a)/(9c).

/// Performance function, eq. (5): `ρ(t) = (ρ0 − ρ∞)·e^{−λt} + ρ∞`.
pub fn performance_bound(rho0: f64, rho_inf: f64, lambda: f64, t: f64) -> f64 {
    (rho0 - rho_inf) * (-lambda * t).exp() + rho_inf
}

/// Error transform, eq. (6): `T(ξ) = ½·ln((1+ξ)/(1−ξ)) = artanh ξ`, defined on (−1, 1).
pub fn transform(xi: f64) -> f64 {
    xi.atanh()
}

/// Jacobian of the transform, eq. (7): `J_T(ξ) = 1/(1 − ξ²)`.
pub fn transform_jacobian(xi: f64) -> f64 {
    1.0 / (1.0 - xi * xi)
}

/// Slope of `J_T(ξ)·T(ξ)`: `J′(ξ) = (1 + 2ξ·artanh ξ)/(1 − ξ²)²`, so that
/// `dh/dδ = J′(δ/ρ)/ρ²`. Used by the step limit and the `stable` self-trigger rule.
pub fn coupling_slope(xi: f64) -> f64 {
    let d = 1.0 - xi * xi;
    (1.0 + 2.0 * xi * transform(xi)) / (d * d)
}

/// Coupling term of eq. (9a)/(9c): `h(δ) = (1/ρ)·J_T(δ/ρ)·T(δ/ρ)` for the
/// disagreement `δ = x̂_i − x̂_j` of one edge.
///
/// Computed from |δ| with the sign applied last, so `h(−δ) = −h(δ)` holds exactly
/// in floating point (libm's `atanh` alone is odd only up to rounding): both ends of an edge hold exactly opposite terms, which is
/// what keeps the average tracking exact (Σ_ij H_ij = 0). Non-finite for |δ| ≥ ρ.
pub fn coupling_term(delta: f64, rho: f64) -> f64 {
    let xi = delta.abs() / rho;
    let magnitude = transform_jacobian(xi) * transform(xi) / rho;
    if delta < 0.0 {
        -magnitude
    } else {
        magnitude
    }
}

/// Whether a modulated error ξ = δ/ρ lies strictly inside the funnel (−1, 1);
/// false for NaN, so a corrupted value never counts as inside.
pub fn inside_funnel(xi: f64) -> bool {
    xi.abs() < 1.0
}

/// One edge's funnel: eq. (5) started at `start` (restarted on plug-and-play).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Funnel {
    pub rho0: f64,
    pub rho_inf: f64,
    pub lambda: f64,
    /// Time at which this funnel's ρ equals ρ0.
    pub start: f64,
}

/// A rejoining edge's funnel, or one restarted after a violation or a failed
/// certificate, starts with ρ0 ≥ this factor times the disagreement it restarts
/// around (plug-and-play).
pub const RESTART_MARGIN: f64 = 1.5;

impl Funnel {
    /// The funnel of an estimator's parameters with initial width `rho0`, started
    /// at `start`.
    pub fn with(params: &bess_config::EstimatorParams, rho0: f64, start: f64) -> Funnel {
        Funnel {
            rho0,
            rho_inf: params.rho_inf,
            lambda: params.lambda,
            start,
        }
    }

    /// Restarted at `start` around a disagreement of `spread`:
    /// ρ0 = max(configured ρ0, [`RESTART_MARGIN`]·spread).
    pub fn restarted(params: &bess_config::EstimatorParams, spread: f64, start: f64) -> Funnel {
        Funnel::with(params, params.rho0.max(RESTART_MARGIN * spread), start)
    }

    /// ρ_l(t); before `start` the funnel is at ρ0.
    pub fn rho(&self, t: f64) -> f64 {
        performance_bound(
            self.rho0,
            self.rho_inf,
            self.lambda,
            (t - self.start).max(0.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn performance_bound_endpoints_and_rate() {
        assert_eq!(performance_bound(0.15, 0.004, 2.0, 0.0), 0.15);
        assert!((performance_bound(0.15, 0.004, 2.0, 50.0) - 0.004).abs() < 1e-15);
        // (ρ − ρ∞) decays exactly at rate λ.
        let a = performance_bound(0.15, 0.004, 2.0, 1.0) - 0.004;
        let b = performance_bound(0.15, 0.004, 2.0, 2.0) - 0.004;
        assert!((a / b - 2f64.exp()).abs() < 1e-9);
    }

    #[test]
    fn transform_matches_log_form_and_is_odd() {
        for &xi in &[-0.99f64, -0.5, 0.0, 0.3, 0.9, 0.999] {
            let log_form = 0.5 * ((1.0 + xi) / (1.0 - xi)).ln();
            assert!((transform(xi) - log_form).abs() < 1e-12);
            // Odd up to rounding only (Rust's atanh is off by ~90 ulp at 0.999), which is why
            // coupling_term works on |δ| and applies the sign last.
            assert!((transform(-xi) + transform(xi)).abs() <= 1e-12 * transform(xi).abs());
        }
        assert!(transform(1.0).is_infinite());
        assert!(transform(1.5).is_nan());
    }

    #[test]
    fn jacobian_is_derivative_of_transform() {
        for &xi in &[-0.9, -0.2, 0.0, 0.5, 0.95] {
            let fd = (transform(xi + 1e-7) - transform(xi - 1e-7)) / 2e-7;
            assert!((fd - transform_jacobian(xi)).abs() / fd < 1e-6);
        }
    }

    #[test]
    fn slope_is_derivative_of_coupling() {
        let rho = 0.01;
        for &d in &[-0.009, -0.004, 0.0, 0.002, 0.008] {
            let fd = (coupling_term(d + 1e-9, rho) - coupling_term(d - 1e-9, rho)) / 2e-9;
            let analytic = coupling_slope(d / rho) / (rho * rho);
            assert!(
                (fd - analytic).abs() / analytic < 1e-5,
                "δ={d}: {fd} vs {analytic}"
            );
        }
    }

    #[test]
    fn coupling_is_exactly_antisymmetric_and_blows_up_at_the_funnel() {
        for &d in &[1e-9, 0.001, 0.0123456789, 0.0399] {
            assert_eq!(coupling_term(-d, 0.04), -coupling_term(d, 0.04));
            assert!(coupling_term(d, 0.04) > 0.0);
        }
        // h = (1/ρ)·J·T at ξ = 0.5: (1/0.04)·(4/3)·artanh(0.5).
        let expected = (1.0 / 0.04) * (4.0 / 3.0) * 0.5f64.atanh();
        assert!((coupling_term(0.02, 0.04) - expected).abs() < 1e-12);
        assert!(!coupling_term(0.04, 0.04).is_finite());
    }

    #[test]
    fn funnel_restart_shifts_time() {
        let f = Funnel {
            rho0: 0.6,
            rho_inf: 0.002,
            lambda: 2.0,
            start: 3.0,
        };
        assert_eq!(f.rho(3.0), 0.6);
        assert_eq!(f.rho(1.0), 0.6);
        assert!((f.rho(4.0) - performance_bound(0.6, 0.002, 2.0, 1.0)).abs() < 1e-15);
    }
}
