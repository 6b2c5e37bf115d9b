//! One tick's observation folded into the running metrics: the active
//! components, non-finite values, funnel ratios, tracking errors in the steady
//! window, the supply–demand balance around the knee, and the trace samples.

use super::{Component, Metrics, Observation, STEADY_RHO_FACTOR, STEADY_TRACKING_CONSTANTS};
use bess_agent::Estimator;

impl Metrics {
    fn recompute_components(&mut self, participating: &[bool], links_up: &[bool]) {
        let (sub, map) = self.graph.active_subgraph(participating, links_up);
        self.components = sub
            .components()
            .into_iter()
            .filter(|c| c.len() >= 2)
            .map(|c| {
                let keep: Vec<bool> = (0..sub.len()).map(|v| c.contains(&v)).collect();
                let all_up = vec![true; sub.edges().len()];
                let (cg, _) = sub.active_subgraph(&keep, &all_up);
                Component {
                    members: c.iter().map(|&v| map[v]).collect(),
                    paper_bound_factor: cg.diameter().unwrap_or(0) as f64 / 2.0,
                    exact_bound_factor: cg.mean_distance_factor().unwrap_or(0.0),
                }
            })
            .collect();
    }

    /// Fold in what a runner saw at one tick.
    pub fn observe(&mut self, o: &Observation) {
        self.ticks += 1;
        self.active_edge_ticks += o.links_up.iter().filter(|&&up| up).count() as u64;
        self.last_time = o.time + self.dt;
        if o.topology_changed {
            self.recompute_components(o.participating, o.links_up);
            if o.tick > 0 {
                self.last_change = o.time;
            }
        }
        self.count_non_finite(o);
        self.funnel_ratios(o);
        for rates in o.h_tilde_rates {
            for (per, &rate) in self.per.iter_mut().zip(rates) {
                per.h_tilde_rate_max = per.h_tilde_rate_max.max(rate);
            }
        }
        for k in 0..2 {
            self.tracking_error(k, o);
        }
        self.supply_demand_balance(o);
        self.last_soc.copy_from_slice(o.soc);
        self.last_connected.copy_from_slice(o.connected);
        if self.trace.as_ref().is_some_and(|t| t.wants(o.tick)) {
            self.sample_trace(o);
        }
    }

    /// NaN/∞ estimates of live agents and setpoints applied.
    fn count_non_finite(&mut self, o: &Observation) {
        for (i, e) in o.estimates.iter().enumerate() {
            if let Some(e) = e {
                if !e[0].is_finite() || !e[1].is_finite() {
                    self.non_finite += 1;
                }
            }
            if o.setpoints[i].is_some_and(|p| !p.is_finite()) {
                self.non_finite += 1;
            }
        }
    }

    /// Funnel ratios on active edges, with the true estimates of both ends.
    fn funnel_ratios(&mut self, o: &Observation) {
        let (edge_ratio_max, per) = (&mut self.edge_ratio_max, &mut self.per);
        self.edge_funnels
            .ratios(o.time, o.estimates, o.links_up, |l, estimator, r| {
                let k = estimator.index();
                edge_ratio_max[l][k] = edge_ratio_max[l][k].max(r);
                per[k].funnel_ratio_max = per[k].funnel_ratio_max.max(r);
                if r >= 1.0 {
                    per[k].funnel_exceeded_ticks += 1;
                }
            });
    }

    /// Estimator `k`'s tracking error against the true average of each component,
    /// and in a steady window its steady error and error/bound ratios.
    fn tracking_error(&mut self, k: usize, o: &Observation) {
        let p = self.params[k];
        let steady_rho = self.edges.iter().enumerate().all(|(l, _)| {
            !o.links_up[l]
                || self
                    .edge_funnels
                    .funnel(l, [Estimator::Power, Estimator::Soc][k])
                    .is_some_and(|f| f.rho(o.time) <= STEADY_RHO_FACTOR * p.rho_inf)
        });
        let settled = o.time - self.last_change >= STEADY_TRACKING_CONSTANTS / p.k_r;
        let steady = steady_rho && settled;
        let mut any = false;
        for c in &self.components {
            let truth: f64 = c
                .members
                .iter()
                .map(|&i| if k == 0 { o.load[i] } else { o.soc[i] })
                .sum::<f64>()
                / c.members.len() as f64;
            for &i in &c.members {
                let Some(e) = o.estimates[i] else { continue };
                let err = (e[k] - truth).abs();
                let err = if err.is_nan() { f64::INFINITY } else { err };
                let per = &mut self.per[k];
                per.tracking_error_max = per.tracking_error_max.max(err);
                if steady {
                    any = true;
                    per.steady_error = per.steady_error.max(err);
                    per.steady_ratio_paper = per
                        .steady_ratio_paper
                        .max(err / (c.paper_bound_factor * p.rho_inf));
                    per.steady_ratio_exact = per
                        .steady_ratio_exact
                        .max(err / (c.exact_bound_factor * p.rho_inf));
                }
            }
        }
        if any {
            self.per[k].steady_ticks += 1;
            self.per[k].steady_start.get_or_insert(o.time);
        }
    }

    /// Supply–demand balance, split at the knee (E_a of connected buses ≤ a1).
    fn supply_demand_balance(&mut self, o: &Observation) {
        let connected: Vec<usize> = (0..o.soc.len()).filter(|&i| o.connected[i]).collect();
        if !connected.is_empty() && self.knee.is_none() {
            let e_a = connected.iter().map(|&i| o.soc[i]).sum::<f64>() / connected.len() as f64;
            if e_a <= self.soc_floor + bess_plant::FLOOR_TOLERANCE {
                self.knee = Some(o.time);
            }
        }
        let gap = (o.balance.supply - o.balance.demand).abs() * self.dt;
        let demand = o.balance.demand.abs() * self.dt;
        if self.knee.is_none() {
            self.imbalance_before += gap;
            self.demand_before += demand;
        } else {
            self.imbalance_after += gap;
            self.demand_after += demand;
        }
    }

    /// One trace sample, with each component's true averages `[D_a, E_a]`.
    fn sample_trace(&mut self, o: &Observation) {
        let mut truth = vec![[f64::NAN; 2]; o.soc.len()];
        for c in &self.components {
            let mean =
                |x: &[f64]| c.members.iter().map(|&i| x[i]).sum::<f64>() / c.members.len() as f64;
            let avg = [mean(o.load), mean(o.soc)];
            for &i in &c.members {
                truth[i] = avg;
            }
        }
        if let Some(tr) = &mut self.trace {
            tr.sample(o, truth, &self.edge_funnels);
        }
    }
}
