//! One distributed dynamic-average-tracking estimator of one agent, eq. (9a)-(9d):
//!
//! ```text
//! ż_i = −k_r·(x̂_i − x_i) − k·Σ_j h_ij(t_k),     x̂_i = z_i + x_i
//! ```
//!
//! with `x_i = D_i` for the power-sharing estimator (P̂_a,i) and `x_i = E_i` for
//! the SoC-balance estimator (Ê_a,i). Since `x̂_i − x_i = z_i`, the state is `z_i`
//! and the held coupling terms are constant between exchanges, so a tick integrates
//! `ż = −k_r z − k·S` with RK4. The funnel guard checks each step: one that would
//! move a monitored ξ past half of its remaining margin forces an exchange on that
//! edge at the next tick (counted), since only a fresh pair can correct it.
//!
//! The `node` mode swaps the law for the Qian2023 stand-in: a proportional
//! estimator `ż_i = −k·Σ_j (x̄_i − x̄_j)` on broadcast values (SoC), and a
//! leader-follower power estimator whose leader is fed the network average load.

use crate::config::{EstimatorConfig, Shared};
use crate::edge::{EdgeLink, Tick};
use crate::funnel::inside_funnel;
use crate::message::{AgentEvent, Cause, EdgeMessage, GuardAction, LinkChange, Payload};
use crate::trigger::node_fires;
use bess_config::TriggerMode;

/// The estimator law in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Law {
    /// Eq. (9a)-(9d) with PPC coupling.
    Ppc,
    /// Node baseline: `x̂ = z + x`, `ż = −k Σ (x̄_i − x̄_j)`.
    Proportional,
    /// Node baseline power estimator, follower: `x̂ = z`, `ż = −k Σ (x̄_i − x̄_j)`.
    Follower,
    /// Node baseline power estimator, leader: `x̂ = D_a` (fed centrally).
    Leader,
}

/// Counters of what the estimator did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorStats {
    pub messages_sent: u64,
    pub forced_triggers: u64,
    pub margin_exchanges: u64,
    pub funnel_violations: u64,
    /// Certified protocol: ticks × edges with C ≥ 1.
    pub certificate_failures: u64,
    /// Certified protocol: ticks × edges whose own model error exceeded β.
    pub prediction_misses: u64,
    /// Certified protocol: edge resets (late updates, skipped ticks).
    pub resyncs: u64,
}

/// What the estimator observed this tick (telemetry).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorTelemetry {
    /// Estimate x̂_i at this tick (before integrating the tick).
    pub estimate: f64,
    /// Largest local |x̂_i − x̂_j(held)|/ρ_ij(t) over this agent's edges; under the
    /// certified protocol the largest certificate C (≥ the true |δ|/ρ).
    pub local_funnel_ratio: f64,
    /// Largest |dh̃/dt| observed on this agent's edges since the previous tick.
    pub h_tilde_rate: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AverageEstimator {
    pub cfg: EstimatorConfig,
    pub law: Law,
    z: f64,
    started: bool,
    edges: Vec<EdgeLink>,
    /// Node baseline: this agent's broadcast x̄_i, and one switching next tick.
    own_broadcast: Option<f64>,
    next_broadcast: Option<(u64, f64)>,
    /// Previous tick's estimate, for dx̂/dt.
    last_estimate: Option<(u64, f64)>,
    /// Rate of the local signal dx_i/dt over the last tick, to predict x(t + dt).
    signal_rate: f64,
    last_signal: Option<(u64, f64)>,
    /// Last tick stepped (a certified edge resets after a skipped tick).
    last_tick: Option<u64>,
    pub stats: EstimatorStats,
}

impl AverageEstimator {
    pub fn new(cfg: EstimatorConfig, law: Law, me: u32, neighbours: &[u32]) -> Self {
        AverageEstimator {
            cfg,
            law,
            z: 0.0,
            started: false,
            edges: neighbours
                .iter()
                .map(|&p| EdgeLink::new(me, p, &cfg))
                .collect(),
            own_broadcast: None,
            next_broadcast: None,
            last_estimate: None,
            signal_rate: 0.0,
            last_signal: None,
            last_tick: None,
            stats: EstimatorStats::default(),
        }
    }

    pub fn edges(&self) -> &[EdgeLink] {
        &self.edges
    }

    /// The link to `peer`, if it is a neighbour.
    pub fn edge(&self, peer: u32) -> Option<&EdgeLink> {
        self.edges.iter().find(|e| e.peer == peer)
    }

    /// x̂_i of the last tick stepped.
    pub fn last_estimate(&self) -> Option<f64> {
        self.last_estimate.map(|(_, x)| x)
    }

    /// The internal state z_i.
    pub fn state(&self) -> f64 {
        self.z
    }

    /// x̂_i given the local signal `x` (and, for the leader, the fed average `fed`).
    pub fn estimate(&self, x: f64, fed: f64) -> f64 {
        match self.law {
            Law::Ppc | Law::Proportional => self.z + x,
            Law::Follower => self.z,
            Law::Leader => fed,
        }
    }

    pub fn link(&mut self, change: LinkChange, tick: u64, events: &mut Vec<AgentEvent>) {
        let kind = self.cfg.kind;
        let peer = match change {
            LinkChange::Down { peer } | LinkChange::Up { peer } => peer,
        };
        if let Some(e) = self.edges.iter_mut().find(|e| e.peer == peer) {
            match change {
                LinkChange::Down { .. } => e.down(kind, events),
                LinkChange::Up { .. } => e.up(tick),
            }
        }
    }

    /// One tick of protocol work: handle this estimator's messages, switch due
    /// pairs, evaluate triggers. Returns the tick's telemetry; sent messages and
    /// events are appended to `out` / `events`.
    #[allow(clippy::too_many_arguments)]
    pub fn exchange(
        &mut self,
        me: u32,
        tick: u64,
        time: f64,
        x: f64,
        fed: f64,
        inbox: &[EdgeMessage],
        sh: &Shared,
        out: &mut Vec<EdgeMessage>,
        events: &mut Vec<AgentEvent>,
    ) -> EstimatorTelemetry {
        if !self.started {
            self.started = true;
            self.z = if self.law == Law::Follower { x } else { 0.0 };
        }
        let estimate = self.estimate(x, fed);
        let rate = match self.last_estimate {
            Some((k, prev)) if k + 1 == tick => (estimate - prev) / sh.dt,
            _ => 0.0,
        };
        self.last_estimate = Some((tick, estimate));
        self.signal_rate = match self.last_signal {
            Some((k, prev)) if k + 1 == tick => (x - prev) / sh.dt,
            _ => 0.0,
        };
        self.last_signal = Some((tick, x));
        let sent_before = out.len();
        let events_before = events.len();
        let cfg = self.cfg;
        let mut ctx = Tick {
            me,
            tick,
            time,
            estimate,
            rate,
            out,
            events,
        };
        // The exchange protocol's messages (the certified edge reads its own below).
        if cfg.certified.is_none() {
            for msg in inbox.iter().filter(|m| m.estimator == cfg.kind) {
                if let Some(e) = self.edges.iter_mut().find(|e| e.peer == msg.from) {
                    e.receive(msg, &mut ctx, &cfg, sh);
                }
            }
        }
        let mut telemetry = EstimatorTelemetry {
            estimate,
            ..Default::default()
        };
        let skipped = self.last_tick.map_or(tick > 0, |k| k + 1 != tick);
        self.last_tick = Some(tick);
        if let (Law::Ppc, Some(c)) = (self.law, cfg.certified) {
            for e in self.edges.iter_mut().filter(|e| e.is_up()) {
                let peer = e.peer;
                // Ticks this end did not step are propagations it missed.
                let (reset, adopt) = if skipped {
                    e.cem.start_reset(tick);
                    (true, None)
                } else {
                    e.cem.receive(inbox, peer, cfg.kind, tick, &cfg.params, &c)
                };
                if let Some(funnel) = adopt {
                    e.set_funnel(funnel);
                }
                if reset {
                    ctx.events.push(AgentEvent::Guard {
                        peer,
                        estimator: cfg.kind,
                        action: GuardAction::Resync,
                    });
                }
                let certificate = e.certified_couple(
                    cfg.kind,
                    tick,
                    (time, sh.dt),
                    estimate,
                    &cfg.params,
                    &c,
                    ctx.events,
                );
                if let Some(cert) = certificate {
                    telemetry.local_funnel_ratio = telemetry.local_funnel_ratio.max(cert);
                }
            }
            self.count(events_before, ctx.events);
            return telemetry;
        }
        for e in &mut self.edges {
            e.apply_due(&mut ctx, &cfg, sh);
            telemetry.h_tilde_rate = telemetry.h_tilde_rate.max(e.trigger(&mut ctx, &cfg, sh));
            if let (Some(held), Some(f)) = (e.held(), e.funnel()) {
                if e.is_up() {
                    let r = (estimate - held.peer_at(time)).abs() / f.rho(time);
                    telemetry.local_funnel_ratio = telemetry.local_funnel_ratio.max(r);
                }
            }
        }
        if sh.mode == TriggerMode::Node {
            self.node_broadcast(&mut ctx);
        }
        self.count(events_before, ctx.events);
        self.stats.messages_sent += (ctx.out.len() - sent_before) as u64;
        telemetry
    }

    /// Counts the tick's events into the stats.
    fn count(&mut self, from: usize, events: &[AgentEvent]) {
        for ev in &events[from..] {
            match ev {
                AgentEvent::Guard { action, .. } => match action {
                    GuardAction::ForcedTrigger => self.stats.forced_triggers += 1,
                    GuardAction::PredictionMissed => self.stats.prediction_misses += 1,
                    GuardAction::Resync => self.stats.resyncs += 1,
                    GuardAction::MarginExchange | GuardAction::Retry => {}
                },
                AgentEvent::FunnelViolation { .. } => self.stats.funnel_violations += 1,
                AgentEvent::CertificateFailed { .. } => self.stats.certificate_failures += 1,
                _ => {}
            }
        }
    }

    /// The linear one-tick prediction of the local signal, x(k) + ẋ·dt, i.e.
    /// 2x(k) − x(k−1); a hold (x(k)) without a previous sample.
    pub fn linear_prediction(&self, x: f64, dt: f64) -> f64 {
        x + self.signal_rate * dt
    }

    /// Certified protocol, after [`AverageEstimator::integrate`]: propagates every
    /// edge's models over the tick and sends the updates the own-error rule asks
    /// for. `x` is the local signal at t, `x_pred` its prediction for t + dt.
    #[allow(clippy::too_many_arguments)]
    pub fn publish(
        &mut self,
        me: u32,
        tick: u64,
        time: f64,
        x: f64,
        x_pred: f64,
        sh: &Shared,
        out: &mut Vec<EdgeMessage>,
    ) {
        let (Law::Ppc, Some(c)) = (self.law, self.cfg.certified) else {
            return;
        };
        let p = self.cfg.params;
        // z is z(k+1) now; the coupling is still S(k).
        let ks = p.k * self.coupling_sum();
        let predicted = self.z + x_pred;
        let rate = -p.k_r * self.z - ks + (x_pred - x) / sh.dt;
        let before = out.len();
        for e in self.edges.iter_mut().filter(|e| e.is_up()) {
            let funnel = e.funnel().copied();
            e.cem
                .propagate(p.k, sh.dt, time + sh.dt, funnel.as_ref(), &c);
            e.cem.publish(
                me,
                e.peer,
                self.cfg.kind,
                tick,
                predicted,
                rate,
                funnel.as_ref(),
                &c,
                out,
            );
        }
        self.stats.messages_sent += (out.len() - before) as u64;
    }

    /// Node baseline: switch to the broadcast sent last tick, broadcast again when
    /// the node trigger fires, and greet peers that just (re)joined.
    fn node_broadcast(&mut self, ctx: &mut Tick) {
        if let Some((k, v)) = self.next_broadcast {
            if k <= ctx.tick {
                self.own_broadcast = Some(v);
                self.next_broadcast = None;
            }
        }
        let fire = match self.own_broadcast {
            None => self.next_broadcast.is_none(),
            Some(last) => {
                self.next_broadcast.is_none()
                    && node_fires(&self.cfg.threshold, last, ctx.estimate, ctx.time)
            }
        };
        let kind = self.cfg.kind;
        for e in self.edges.iter_mut().filter(|e| e.is_up()) {
            let greeting = std::mem::take(&mut e.needs_greeting);
            // A broadcast carries the new estimate; a greeting repeats the current
            // broadcast value to a peer that just (re)joined.
            let value = match (fire, greeting, self.own_broadcast) {
                (true, _, _) => Some((ctx.estimate, Cause::Trigger)),
                (false, true, current) => current.map(|c| (c, Cause::Startup)),
                _ => None,
            };
            if let Some((value, cause)) = value {
                ctx.out.push(EdgeMessage {
                    from: ctx.me,
                    to: e.peer,
                    estimator: kind,
                    seq: 0,
                    sent_tick: ctx.tick,
                    payload: Payload::Sample { value },
                    cause,
                });
            }
        }
        if fire {
            self.next_broadcast = Some((ctx.tick + 1, ctx.estimate));
        }
    }

    /// `S = Σ_j H_ij`: the PPC coupling, or the linear baseline's `Σ (x̄_i − x̄_j)`.
    pub fn coupling_sum(&self) -> f64 {
        match self.law {
            Law::Ppc => self.edges.iter().map(EdgeLink::coupling).sum(),
            Law::Proportional | Law::Follower => match self.own_broadcast {
                Some(own) => self
                    .edges
                    .iter()
                    .filter(|e| e.is_up())
                    .filter_map(|e| e.peer_broadcast.map(|p| own - p))
                    .sum(),
                None => 0.0,
            },
            Law::Leader => 0.0,
        }
    }

    /// Advances z over one tick `[t, t + dt]` with the coupling held, by RK4, and
    /// runs the funnel guard's margin check on the step. `x` is the local signal at t.
    pub fn integrate(&mut self, time: f64, dt: f64, x: f64, sh: &Shared) {
        let (c, s) = match self.law {
            Law::Ppc => (self.cfg.params.k_r, self.cfg.params.k * self.coupling_sum()),
            Law::Proportional | Law::Follower => (0.0, self.cfg.params.k * self.coupling_sum()),
            Law::Leader => return,
        };
        let z1 = rk4(self.z, dt, c, s);
        if self.law == Law::Ppc
            && self.cfg.certified.is_none()
            && matches!(sh.mode, TriggerMode::Event | TriggerMode::SelfTriggered)
        {
            let x1 = x + self.signal_rate * dt;
            for e in self.edges.iter_mut() {
                if let (true, Some(h), Some(f)) =
                    (e.is_up(), e.held().copied(), e.funnel().copied())
                {
                    let xi0 = ((self.z + x - h.peer_at(time)) / f.rho(time)).abs();
                    let xi1 = ((z1 + x1 - h.peer_at(time + dt)) / f.rho(time + dt)).abs();
                    if inside_funnel(xi0) && xi1 > xi0 + 0.5 * (1.0 - xi0) {
                        e.force_exchange = true;
                    }
                }
            }
        }
        self.z = z1;
    }
}

/// One classical RK4 step of `ż = −c·z − s`.
pub fn rk4(z: f64, dt: f64, c: f64, s: f64) -> f64 {
    let f = |z: f64| -c * z - s;
    let k1 = f(z);
    let k2 = f(z + 0.5 * dt * k1);
    let k3 = f(z + 0.5 * dt * k2);
    let k4 = f(z + dt * k3);
    z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_matches_the_exact_solution() {
        // ż = −c z − s ⇒ z(t) = (z0 + s/c)·e^{−ct} − s/c.
        let (c, s, z0, dt) = (5.0, 0.3, 0.2, 1e-3);
        let mut z = z0;
        for _ in 0..1000 {
            z = rk4(z, dt, c, s);
        }
        let exact = (z0 + s / c) * (-c * 1.0f64).exp() - s / c;
        assert!((z - exact).abs() < 1e-12, "{z} vs {exact}");
    }

    #[test]
    fn rk4_with_zero_rate_is_euler_exact() {
        assert_eq!(rk4(1.0, 0.5, 0.0, 2.0), 0.0);
    }
}
