//! Power allocation: eq. (Pcal) and its variants.

use bess_config::AllocationRule;

/// The setpoint `P_i` from the local SoC `E_i`, local load `D_i` and the two
/// estimates.
///
/// - `Paper`, eq. (Pcal): `P_i = E_i / max(a1, Ê_a,i) · P̂_a,i`.
/// - `UsableEnergy`: `P_i = max(0, E_i − a1) / max(ε, Ê_a,i − a1) · P̂_a,i`, which
///   makes every battery reach a1 at the same time.
/// - `Local`: `P_i = D_i`, no cooperation (depletion baseline).
pub fn allocate(
    rule: AllocationRule,
    soc_floor: f64,
    epsilon: f64,
    soc: f64,
    load: f64,
    power_estimate: f64,
    soc_estimate: f64,
) -> f64 {
    match rule {
        AllocationRule::Paper => soc / soc_floor.max(soc_estimate) * power_estimate,
        AllocationRule::UsableEnergy => {
            (soc - soc_floor).max(0.0) / epsilon.max(soc_estimate - soc_floor) * power_estimate
        }
        AllocationRule::Local => load,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn pcal_formula() {
        assert_eq!(
            allocate(AllocationRule::Paper, 0.1, 1e-3, 0.8, 0.0, 0.1, 0.5),
            0.8 / 0.5 * 0.1
        );
        // Below the floor the denominator is a1.
        assert_eq!(
            allocate(AllocationRule::Paper, 0.1, 1e-3, 0.05, 0.0, 0.1, 0.07),
            0.05 / 0.1 * 0.1
        );
        assert_eq!(
            allocate(AllocationRule::Local, 0.1, 1e-3, 0.05, 0.3, 0.1, 0.07),
            0.3
        );
        assert_eq!(
            allocate(AllocationRule::UsableEnergy, 0.1, 1e-3, 0.09, 0.3, 0.1, 0.5),
            0.0
        );
    }

    proptest! {
        /// With exact estimates (Ê = E_a, P̂ = D_a) the allocations sum to the demand:
        /// Σ P_i = n·P̂ (supply–demand balance of Proposition 1).
        #[test]
        fn allocation_sums_to_the_estimate(
            socs in proptest::collection::vec(0.11f64..1.0, 1..13),
            p_hat in 0.0f64..1.0,
            a1 in 0.01f64..0.1,
            usable in any::<bool>(),
        ) {
            let n = socs.len() as f64;
            let e_a = socs.iter().sum::<f64>() / n;
            let rule = if usable { AllocationRule::UsableEnergy } else { AllocationRule::Paper };
            let total: f64 = socs.iter().map(|&e| allocate(rule, a1, 1e-9, e, 0.0, p_hat, e_a)).sum();
            prop_assert!((total - n * p_hat).abs() <= 1e-9 * (1.0 + n * p_hat));
        }
    }
}
