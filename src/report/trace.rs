//! A run's time series, sampled for figures: what [`crate::Metrics`] sees each tick
//! (SoC, loads, setpoints, estimates against the true averages they track, each
//! edge's consensus error |δ_l| against its funnel ρ_l, ΣP vs ΣD) plus every edge
//! message. Filled by the same metrics the report comes from, so a figure shows
//! exactly what the report judged.

use crate::report::Observation;
use bess_agent::{EdgeFunnels, Estimator};

/// One sampled tick. `NaN` marks "none" (no live agent, link down, no funnel).
#[derive(Debug, Clone, Default)]
pub struct TraceSample {
    pub time: f64,
    pub soc: Vec<f64>,
    pub load: Vec<f64>,
    pub power: Vec<f64>,
    /// `[P̂, Ê]` per battery.
    pub estimate: Vec<[f64; 2]>,
    /// The true averages each battery's estimates track (its component's mean of
    /// loads and of SoC).
    pub truth: Vec<[f64; 2]>,
    /// Per graph edge and estimator: |x̂_a − x̂_b|.
    pub delta: Vec<[f64; 2]>,
    /// Per graph edge and estimator: ρ_l(t).
    pub rho: Vec<[f64; 2]>,
    pub supply: f64,
    pub demand: f64,
}

/// One edge message: time, from, to, estimator (0 power, 1 SoC).
pub type TracedEvent = (f64, u32, u32, u8);

#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Battery ids (file order) and graph edges (as ids).
    pub ids: Vec<u32>,
    pub edges: Vec<(u32, u32)>,
    pub samples: Vec<TraceSample>,
    pub events: Vec<TracedEvent>,
    /// Sample every `every`-th tick (and every tick of the first `dense` ticks,
    /// where the funnels are steep).
    pub every: u64,
    pub dense: u64,
}

impl Trace {
    /// About `samples` samples over `ticks` ticks.
    pub fn new(ids: Vec<u32>, edges: Vec<(u32, u32)>, ticks: u64, samples: u64) -> Trace {
        Trace {
            ids,
            edges,
            every: (ticks / samples.max(1)).max(1),
            dense: (ticks / 100).min(500),
            ..Trace::default()
        }
    }

    pub(crate) fn wants(&self, tick: u64) -> bool {
        tick < self.dense || tick.is_multiple_of(self.every)
    }

    pub(crate) fn sample(&mut self, o: &Observation, truth: Vec<[f64; 2]>, funnels: &EdgeFunnels) {
        let none = [f64::NAN; 2];
        let edges = funnels.edges();
        let delta = edges
            .iter()
            .enumerate()
            .map(
                |(l, &(a, b))| match (o.links_up[l], o.estimates[a], o.estimates[b]) {
                    (true, Some(xa), Some(xb)) => [(xa[0] - xb[0]).abs(), (xa[1] - xb[1]).abs()],
                    _ => none,
                },
            )
            .collect();
        let rho = (0..edges.len())
            .map(|l| {
                [Estimator::Power, Estimator::Soc]
                    .map(|e| funnels.funnel(l, e).map_or(f64::NAN, |f| f.rho(o.time)))
            })
            .collect();
        self.samples.push(TraceSample {
            time: o.time,
            soc: o.soc.to_vec(),
            load: o.load.to_vec(),
            power: o.setpoints.iter().map(|p| p.unwrap_or(f64::NAN)).collect(),
            estimate: o.estimates.iter().map(|e| e.unwrap_or(none)).collect(),
            truth,
            delta,
            rho,
            supply: o.balance.supply,
            demand: o.balance.demand,
        });
    }
}
