//! The per-tick check of the certified protocol's proof, shared by the certified
//! tests and the property tests over random graphs.

use bess_agent::Estimator;
use bess_hil::Sim;

/// What [`sim_checking_the_proof`] saw.
pub struct Checked {
    pub report: bess_hil::Report,
    /// Largest certificate, largest true |δ|/ρ, over the edge-ticks where both
    /// ends held the same certified state.
    pub c_max: f64,
    pub ratio_max: f64,
    /// Largest certificate per edge (battery ids, low first) and estimator.
    pub edge_c_max: std::collections::HashMap<(u32, u32, Estimator), f64>,
    pub checked: u64,
    /// Edge-ticks where the two ends' states differed, and the longest run of them
    /// on one edge and estimator.
    pub mismatched: u64,
    pub longest_mismatch: u64,
}

impl Checked {
    /// Prints the report and how often the two ends' states differed.
    pub fn print(&self) {
        println!("{}", self.report);
        println!(
            "mismatched edge-ticks {} of {}, longest {}",
            self.mismatched,
            self.mismatched + self.checked,
            self.longest_mismatch
        );
    }
}

/// Runs `sim` on `v`, checking at every tick and on every edge and estimator the
/// facts the proof rests on: both ends computed the same certificate and
/// opposite terms (common knowledge; with `lossless`, at every tick, otherwise
/// the stretches where they differ are counted), and where they agree the
/// certificate bounds the true disagreement of the two estimates, |δ|/ρ ≤ C.
pub fn sim_checking_the_proof(v: &bess_config::ValidScenario, lossless: bool) -> Checked {
    let mut sim = Sim::new(v);
    let (mut c_max, mut ratio_max, mut checked) = (0.0f64, 0.0f64, 0u64);
    let (mut mismatched, mut longest) = (0u64, 0u64);
    let mut runs = std::collections::HashMap::new();
    let mut edge_c_max = std::collections::HashMap::new();
    let mut tick = 0u64;
    while !sim.done() {
        sim.step();
        let time = tick as f64 * v.scenario.time.step;
        for (a, b, x, y) in super::live_edges(&sim, v) {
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
                let m = edge_c_max.entry((v.ids[a], v.ids[b], e)).or_insert(0.0f64);
                *m = m.max(c);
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
        edge_c_max,
        checked,
        mismatched,
        longest_mismatch: longest,
    }
}
