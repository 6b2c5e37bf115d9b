//! The funnel ρ_l(t) of every edge of the graph as seen from outside the agents:
//! started at ρ0 at t = 0, restarted where an end reports `FunnelStarted` (its ρ0
//! and start, eq. 5), gone where it reports `EdgeDropped`. With both ends'
//! estimates of one tick it gives the edge's true ratio |x̂_a − x̂_b| / ρ_l(t),
//! which must stay under 1 (eq. 8) — the quantity neither agent knows alone (each
//! holds only its neighbour's last sent estimate). The run report and the live
//! observer both measure it through this one type.

use crate::funnel::Funnel;
use crate::message::{AgentEvent, Estimator};
use bess_config::EstimatorParams;

/// Per edge of the graph and per estimator, the funnel its two ends run.
#[derive(Debug, Clone)]
pub struct EdgeFunnels {
    ids: Vec<u32>,
    /// The graph's edges, as battery indices (a < b).
    edges: Vec<(usize, usize)>,
    params: [EstimatorParams; 2],
    funnels: Vec<[Option<Funnel>; 2]>,
}

impl EdgeFunnels {
    /// Every edge's funnels at the start: ρ0 of its estimator, started at t = 0.
    /// `params` in [`Estimator::index`] order.
    pub fn new(ids: &[u32], edges: &[(usize, usize)], params: [EstimatorParams; 2]) -> Self {
        let at_start = |p: &EstimatorParams| Some(Funnel::with(p, p.rho0, 0.0));
        EdgeFunnels {
            ids: ids.to_vec(),
            edges: edges.to_vec(),
            params,
            funnels: edges
                .iter()
                .map(|_| [at_start(&params[0]), at_start(&params[1])])
                .collect(),
        }
    }

    /// The graph's edges, as battery indices.
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }

    /// The battery ids of edge `l`'s ends.
    pub fn ends(&self, l: usize) -> Option<(u32, u32)> {
        let &(a, b) = self.edges.get(l)?;
        Some((*self.ids.get(a)?, *self.ids.get(b)?))
    }

    /// The edge between batteries `a` and `b` (ids), if the graph has one.
    pub fn edge_of(&self, a: u32, b: u32) -> Option<usize> {
        let ia = self.ids.iter().position(|&x| x == a)?;
        let ib = self.ids.iter().position(|&x| x == b)?;
        bess_config::graph::edge_between(&self.edges, ia, ib)
    }

    /// Agent `from` reported `e`: a funnel (re)start or a dropped edge changes the
    /// edge's funnel; every other event leaves them as they are. Returns the edge
    /// the event changed.
    pub fn on_agent_event(&mut self, from: u32, e: &AgentEvent) -> Option<usize> {
        match *e {
            AgentEvent::FunnelStarted {
                peer,
                estimator,
                rho0,
                start,
                ..
            } => {
                let l = self.edge_of(from, peer)?;
                let p = &self.params[estimator.index()];
                self.funnels[l][estimator.index()] = Some(Funnel::with(p, rho0, start));
                Some(l)
            }
            AgentEvent::EdgeDropped { peer, estimator } => {
                let l = self.edge_of(from, peer)?;
                self.funnels[l][estimator.index()] = None;
                Some(l)
            }
            _ => None,
        }
    }

    /// Edge `l`'s funnel of `estimator` (`None`: dropped).
    pub fn funnel(&self, l: usize, estimator: Estimator) -> Option<&Funnel> {
        self.funnels.get(l)?[estimator.index()].as_ref()
    }

    /// At time `t`, for every edge that is up (`links_up`, per edge), has a funnel,
    /// and whose both ends have estimates (`estimates[i]` = `[P̂_a,i, Ê_a,i]`, `None`
    /// for a battery without a live agent): `each(edge, estimator, ratio)` with
    /// ratio = |x̂_a − x̂_b| / ρ_l(t) (eq. 8 holds while it is < 1; a NaN is ∞).
    pub fn ratios(
        &self,
        t: f64,
        estimates: &[Option<[f64; 2]>],
        links_up: &[bool],
        mut each: impl FnMut(usize, Estimator, f64),
    ) {
        for (l, &(a, b)) in self.edges.iter().enumerate() {
            if !links_up.get(l).copied().unwrap_or(false) {
                continue;
            }
            let (Some(Some(xa)), Some(Some(xb))) = (estimates.get(a), estimates.get(b)) else {
                continue;
            };
            for estimator in [Estimator::Power, Estimator::Soc] {
                let k = estimator.index();
                if let Some(f) = self.funnels[l][k] {
                    let r = (xa[k] - xb[k]).abs() / f.rho(t);
                    each(l, estimator, if r.is_nan() { f64::INFINITY } else { r });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(rho0: f64, rho_inf: f64, lambda: f64) -> EstimatorParams {
        EstimatorParams {
            rho0,
            rho_inf,
            lambda,
            k: 1.0,
            k_r: 2.0 * lambda,
        }
    }

    /// A path 1 – 2 – 3.
    fn path() -> EdgeFunnels {
        EdgeFunnels::new(
            &[1, 2, 3],
            &[(0, 1), (1, 2)],
            [params(2.0, 0.1, 1.0), params(1.0, 0.05, 2.0)],
        )
    }

    fn collect(
        f: &EdgeFunnels,
        t: f64,
        x: &[Option<[f64; 2]>],
        up: &[bool],
    ) -> Vec<(usize, usize, f64)> {
        let mut v = Vec::new();
        f.ratios(t, x, up, |l, e, r| v.push((l, e.index(), r)));
        v
    }

    #[test]
    fn the_ratio_is_the_disagreement_over_the_funnel_at_that_time() {
        let f = path();
        let x = [Some([1.0, 0.5]), Some([0.0, 0.25]), None];
        let got = collect(&f, 0.0, &x, &[true, true]);
        // Edge 1–3 has no estimate at battery 3; at t = 0 ρ = ρ0.
        assert_eq!(got, vec![(0, 0, 0.5), (0, 1, 0.25)]);
        let later = collect(&f, 1.0, &x, &[true, true]);
        let rho = (2.0 - 0.1) * (-1.0f64).exp() + 0.1;
        assert!((later[0].2 - 1.0 / rho).abs() < 1e-12);
        // A link that is down is not judged.
        assert!(collect(&f, 0.0, &x, &[false, true]).is_empty());
    }

    #[test]
    fn restarts_and_drops_follow_the_agents_events() {
        let mut f = path();
        let start = AgentEvent::FunnelStarted {
            peer: 3,
            estimator: Estimator::Soc,
            rho0: 4.0,
            start: 1.0,
            restart: true,
        };
        assert_eq!(f.on_agent_event(2, &start), Some(1));
        let x = [None, Some([0.0, 0.0]), Some([0.0, 2.0])];
        assert_eq!(
            collect(&f, 1.0, &x, &[true, true]),
            vec![(1, 0, 0.0), (1, 1, 0.5)]
        );
        let drop = AgentEvent::EdgeDropped {
            peer: 2,
            estimator: Estimator::Power,
        };
        assert_eq!(f.on_agent_event(3, &drop), Some(1));
        assert_eq!(collect(&f, 1.0, &x, &[true, true]), vec![(1, 1, 0.5)]);
        // No such edge, or an event that does not touch funnels.
        let unknown = AgentEvent::EdgeDropped {
            peer: 3,
            estimator: Estimator::Power,
        };
        assert_eq!(f.on_agent_event(1, &unknown), None);
        let violation = AgentEvent::FunnelViolation {
            peer: 3,
            estimator: Estimator::Soc,
            xi: 1.5,
        };
        assert_eq!(f.on_agent_event(2, &violation), None);
        assert_eq!(f.ends(1), Some((2, 3)));
    }

    #[test]
    fn a_nan_estimate_is_an_infinite_ratio() {
        let f = path();
        let x = [Some([f64::NAN, 0.0]), Some([0.0, 0.0]), None];
        let got = collect(&f, 0.0, &x, &[true, true]);
        assert_eq!(got[0], (0, 0, f64::INFINITY));
    }
}
