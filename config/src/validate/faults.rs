//! The link faults (`[[link_fault]]`): probabilities, delays, the link they name
//! and their time window.

use super::topology::Topology;
use super::Problems;
use crate::schema::LinkFault;

/// Every link fault: drop and duplicate probabilities in [0, 1], delay + jitter at
/// most 10 000 ticks, a named link that is a graph edge, `until` not before `from`.
pub(super) fn check_link_faults(p: &mut Problems, faults: &[LinkFault], topology: &Topology) {
    for (k, lf) in faults.iter().enumerate() {
        let f = |x: &str| format!("link_fault[{k}].{x}");
        for (name, prob) in [("drop", lf.drop), ("duplicate", lf.duplicate)] {
            p.check(
                (0.0..=1.0).contains(&prob),
                &f(name),
                prob,
                "a probability must lie in [0, 1]",
            );
        }
        if lf.delay_ticks + lf.jitter_ticks > 10_000 {
            p.add(
                f("delay_ticks"),
                lf.delay_ticks + lf.jitter_ticks,
                "delay + jitter must be ≤ 10000 ticks",
            );
        }
        if let Some([a, b]) = lf.link {
            let known = match (topology.index_of(a), topology.index_of(b)) {
                (Some(ia), Some(ib)) => topology.edges.contains(&(ia.min(ib), ia.max(ib))),
                _ => false,
            };
            if !known {
                p.add(
                    f("link"),
                    format!("[{a}, {b}]"),
                    "not an edge of graph.edges",
                );
            }
        }
        if let (Some(from), Some(until)) = (lf.from, lf.until) {
            if until < from {
                p.add(
                    f("until"),
                    until,
                    format!("must not be before from = {from}"),
                );
            }
        }
    }
}
