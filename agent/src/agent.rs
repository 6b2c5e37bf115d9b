//! One battery agent: two estimators, the trigger protocol and the allocation,
//! as one pure step function (state, measurement, received messages) →
//! (new state, messages to send, power setpoint).

use crate::allocation::allocate;
use crate::config::AgentConfig;
use crate::estimator::{AverageEstimator, EstimatorStats, EstimatorTelemetry, Law};
use crate::message::{AgentEvent, EdgeMessage, Estimator, LinkChange};
use crate::transport::Verdict;
use bess_config::{soc_step, Protocol, TriggerMode};

/// The plant's measurement of this battery at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// E_i(t_k).
    pub soc: f64,
    /// D_i(t_k).
    pub load: f64,
    /// Whether the battery's bus is connected to the network.
    pub connected: bool,
    /// Node baseline leader only: the network average load D_a(t_k); else 0.
    pub average_load: f64,
}

/// Everything an agent consumes at one tick.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    pub tick: u64,
    /// Simulated time of the tick (tick·step).
    pub time: f64,
    pub measurement: Measurement,
    /// Link changes that take effect at this tick.
    pub links: &'a [LinkChange],
    /// Messages delivered for this tick (sent at earlier ticks), in any order.
    pub inbox: &'a [EdgeMessage],
}

/// The agent's decision for the tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// P_i, eq. (Pcal).
    pub power: f64,
    /// P̂_a,i(t_k).
    pub power_estimate: f64,
    /// Ê_a,i(t_k).
    pub soc_estimate: f64,
}

/// Everything an agent produces at one tick. Reused across ticks (cleared by
/// [`Agent::step`]) so the real-time path does not allocate.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    pub setpoint: Setpoint,
    /// Messages to deliver to neighbours at the next tick.
    pub messages: Vec<EdgeMessage>,
    pub events: Vec<AgentEvent>,
    /// Per estimator (index [`Estimator::index`]).
    pub telemetry: [EstimatorTelemetry; 2],
    /// What the transport does with each of `messages` (lossy links), same order.
    pub verdicts: Vec<Verdict>,
}

/// One battery agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub config: AgentConfig,
    estimators: [AverageEstimator; 2],
    inbox: Vec<EdgeMessage>,
}

impl Agent {
    pub fn new(config: AgentConfig) -> Agent {
        let (power_law, soc_law) = match config.shared.mode {
            TriggerMode::Node if config.is_leader => (Law::Leader, Law::Proportional),
            TriggerMode::Node => (Law::Follower, Law::Proportional),
            _ => (Law::Ppc, Law::Ppc),
        };
        let estimators = [
            AverageEstimator::new(config.power, power_law, config.id, &config.neighbours),
            AverageEstimator::new(config.soc, soc_law, config.id, &config.neighbours),
        ];
        Agent {
            config,
            estimators,
            inbox: Vec::new(),
        }
    }

    pub fn id(&self) -> u32 {
        self.config.id
    }

    pub fn estimator(&self, e: Estimator) -> &AverageEstimator {
        &self.estimators[e.index()]
    }

    pub fn stats(&self) -> [EstimatorStats; 2] {
        [self.estimators[0].stats, self.estimators[1].stats]
    }

    /// One tick. Deterministic: the inbox is processed in canonical order, so the
    /// result does not depend on the order messages arrived in.
    pub fn step(&mut self, input: &StepInput, out: &mut StepOutput) {
        out.messages.clear();
        out.events.clear();
        for &change in input.links {
            for e in &mut self.estimators {
                e.link(change, input.tick, &mut out.events);
            }
        }
        self.inbox.clear();
        self.inbox.extend_from_slice(input.inbox);
        self.inbox.sort_by(|a, b| {
            a.order_key()
                .partial_cmp(&b.order_key())
                .unwrap_or(std::cmp::Ordering::Equal)
        });

        let m = input.measurement;
        let me = self.config.id;
        let sh = self.config.shared;
        let signals = [(m.load, m.average_load), (m.soc, 0.0)];
        for (k, est) in self.estimators.iter_mut().enumerate() {
            let (x, fed) = signals[k];
            out.telemetry[k] = est.exchange(
                me,
                input.tick,
                input.time,
                x,
                fed,
                &self.inbox,
                &sh,
                &mut out.messages,
                &mut out.events,
            );
        }
        let power_estimate = out.telemetry[0].estimate;
        let soc_estimate = out.telemetry[1].estimate;
        out.setpoint = Setpoint {
            power: allocate(
                self.config.allocation,
                self.config.soc_floor,
                self.config.epsilon,
                m.soc,
                m.load,
                power_estimate,
                soc_estimate,
            ),
            power_estimate,
            soc_estimate,
        };
        for (k, est) in self.estimators.iter_mut().enumerate() {
            est.integrate(input.time, sh.dt, signals[k].0, &sh);
        }
        if sh.protocol == Protocol::Certified {
            // The certified updates predict x(k+1): the load linearly, the SoC by
            // the plant's own eq. (1) step with this tick's setpoint.
            let soc_next = if m.connected {
                soc_step(m.soc, out.setpoint.power, sh.dt, self.config.time_scale)
            } else {
                m.soc
            };
            let predictions = [
                self.estimators[0].linear_prediction(m.load, sh.dt),
                soc_next,
            ];
            for (k, est) in self.estimators.iter_mut().enumerate() {
                est.publish(
                    me,
                    input.tick,
                    input.time,
                    signals[k].0,
                    predictions[k],
                    &sh,
                    &mut out.messages,
                );
            }
        }
        out.verdicts.clear();
        for m in &out.messages {
            let v = if self.config.transport.is_lossless() {
                Verdict::DELIVER
            } else {
                self.config.transport.verdict(m)
            };
            if v.is_fault() {
                out.events.push(AgentEvent::LinkFault {
                    peer: m.to,
                    estimator: m.estimator,
                    copies: v.copies,
                    delay_ticks: v.delay_ticks,
                });
            }
            out.verdicts.push(v);
        }
    }
}

#[cfg(test)]
mod tests {
    //! The edge exchange protocol between two hand-driven agents.
    use super::*;
    use crate::config::{EstimatorConfig, Shared};
    use crate::message::{GuardAction, Payload};
    use crate::trigger::Threshold;
    use bess_config::{AllocationRule, EstimatorParams, PeerModel, SelfRule};

    fn config(id: u32, peer: u32, mode: TriggerMode) -> AgentConfig {
        let est = |kind, rho0, rho_inf, k| EstimatorConfig {
            kind,
            params: EstimatorParams {
                k,
                k_r: 5.0,
                rho0,
                rho_inf,
                lambda: 2.0,
            },
            threshold: Threshold {
                c0: 4.0,
                c1: 20.0,
                alpha: 1.0,
            },
            h_bar: Some(1000.0),
            certified: None,
        };
        AgentConfig {
            id,
            neighbours: vec![peer],
            shared: Shared {
                mode,
                protocol: Protocol::Exchange,
                peer_model: PeerModel::Linear,
                period_ticks: 1,
                self_rule: SelfRule::Stable,
                xi_bar: 0.5,
                stable_safety: 0.9,
                lambda_max: 2.0,
                apply_lag: 1,
                retry_ticks: 10,
                dt: 1e-4,
            },
            power: est(Estimator::Power, 0.15, 0.004, 0.01),
            soc: est(Estimator::Soc, 0.10, 0.002, 0.003),
            soc_floor: 0.1,
            time_scale: 1.0,
            allocation: AllocationRule::Paper,
            epsilon: 1e-3,
            is_leader: false,
            transport: Default::default(),
        }
    }

    /// `config` under the certified protocol on a lossy link (acknowledged).
    fn certified_config(id: u32, peer: u32) -> AgentConfig {
        let mut c = config(id, peer, TriggerMode::Event);
        c.shared.protocol = Protocol::Certified;
        for e in [&mut c.power, &mut c.soc] {
            e.certified = Some(bess_config::CertifiedParams {
                sigma_inf: 0.03,
                sigma0: 0.4,
                sigma_decay: 2.0,
                bound: 1e-9,
                first_bound: 1e-9,
                acknowledged: true,
                apply_delay: 1,
            });
        }
        c
    }

    struct Pair {
        a: Agent,
        b: Agent,
        out: [StepOutput; 2],
        in_flight: Vec<EdgeMessage>,
        tick: u64,
    }

    impl Pair {
        fn new(mode: TriggerMode) -> Pair {
            Pair::of(config(1, 2, mode), config(2, 1, mode))
        }
        /// Agents 1 and 2 with these configs.
        fn of(a: AgentConfig, b: AgentConfig) -> Pair {
            Pair {
                a: Agent::new(a),
                b: Agent::new(b),
                out: Default::default(),
                in_flight: Vec::new(),
                tick: 0,
            }
        }
        /// One tick; `keep` filters what is delivered next tick.
        fn step(&mut self, links: [&[LinkChange]; 2], keep: impl Fn(&EdgeMessage) -> bool) {
            let t = self.tick as f64 * 1e-4;
            let inbox: Vec<EdgeMessage> = self.in_flight.drain(..).filter(|m| keep(m)).collect();
            let meas = [(0.9, 0.10), (0.8, 0.14)];
            for (k, agent) in [&mut self.a, &mut self.b].into_iter().enumerate() {
                let mine: Vec<EdgeMessage> = inbox
                    .iter()
                    .filter(|m| m.to == agent.id())
                    .copied()
                    .collect();
                let input = StepInput {
                    tick: self.tick,
                    time: t,
                    measurement: Measurement {
                        soc: meas[k].0,
                        load: meas[k].1,
                        connected: true,
                        average_load: 0.0,
                    },
                    links: links[k],
                    inbox: &mine,
                };
                agent.step(&input, &mut self.out[k]);
            }
            for o in &self.out {
                self.in_flight.extend_from_slice(&o.messages);
            }
            self.tick += 1;
        }
        fn held(&self, e: Estimator) -> (Option<f64>, Option<f64>) {
            let h = |a: &Agent| a.estimator(e).edges()[0].held().map(|h| h.h);
            (h(&self.a), h(&self.b))
        }
    }

    #[test]
    fn first_exchange_switches_both_ends_together_with_opposite_terms() {
        let mut p = Pair::new(TriggerMode::Event);
        p.step([&[], &[]], |_| true); // tick 0: agent 1 (lower id) requests
        assert!(matches!(p.in_flight[0].payload, Payload::Request { .. }));
        assert_eq!(
            p.in_flight.len(),
            2,
            "one request per estimator, from agent 1 only"
        );
        p.step([&[], &[]], |_| true); // tick 1: agent 2 replies, switch scheduled for tick 2
        assert_eq!(p.held(Estimator::Power), (None, None));
        p.step([&[], &[]], |_| true); // tick 2: both switch
        for e in Estimator::BOTH {
            let (a, b) = p.held(e);
            let (a, b) = (
                a.expect("agent 1 holds a term"),
                b.expect("agent 2 holds a term"),
            );
            assert_eq!(a, -b, "{e:?}: H_12 = −H_21 exactly");
            assert!(a != 0.0);
        }
    }

    #[test]
    fn link_down_drops_held_terms_at_both_ends() {
        let mut p = Pair::new(TriggerMode::Event);
        for _ in 0..3 {
            p.step([&[], &[]], |_| true);
        }
        assert!(p.held(Estimator::Power).0.is_some());
        let down = [LinkChange::Down { peer: 2 }];
        let down2 = [LinkChange::Down { peer: 1 }];
        p.step([&down, &down2], |_| true);
        assert_eq!(
            p.held(Estimator::Power),
            (None, None),
            "held terms dropped on departure"
        );
        assert!(p.out.iter().all(|o| o
            .events
            .iter()
            .any(|e| matches!(e, AgentEvent::EdgeDropped { .. }))));
    }

    #[test]
    fn rejoin_restarts_the_funnel_around_the_measured_disagreement() {
        let mut p = Pair::new(TriggerMode::Event);
        let (down_a, down_b) = (
            [LinkChange::Down { peer: 2 }],
            [LinkChange::Down { peer: 1 }],
        );
        p.step([&down_a, &down_b], |_| true);
        let (up_a, up_b) = ([LinkChange::Up { peer: 2 }], [LinkChange::Up { peer: 1 }]);
        p.step([&up_a, &up_b], |_| true);
        p.step([&[], &[]], |_| true);
        p.step([&[], &[]], |_| true);
        let started: Vec<_> = p
            .out
            .iter()
            .flat_map(|o| o.events.iter())
            .filter_map(|e| match e {
                AgentEvent::FunnelStarted {
                    estimator: Estimator::Soc,
                    rho0,
                    restart: true,
                    ..
                } => Some(*rho0),
                _ => None,
            })
            .collect();
        // SoC 0.9 vs 0.8: |δ| = 0.1 ⇒ ρ0 = max(0.10, 1.5·0.1) = 0.15 at both ends.
        assert_eq!(started.len(), 2, "{started:?}");
        assert!(
            (started[0] - 0.15).abs() < 1e-12 && started[0] == started[1],
            "{started:?}"
        );
        let (a, b) = p.held(Estimator::Soc);
        assert_eq!(a.map(|x| -x), b);
    }

    #[test]
    fn a_lost_reply_is_repaired_by_the_retry_within_retry_ticks() {
        let mut p = Pair::new(TriggerMode::Event);
        p.step([&[], &[]], |_| true);
        p.step([&[], &[]], |_| true);
        // Lose agent 2's reply: agent 2 switches at tick 2, agent 1 does not.
        p.step([&[], &[]], |m| !matches!(m.payload, Payload::Reply { .. }));
        let (a, b) = p.held(Estimator::Power);
        assert!(a.is_none() && b.is_some(), "one-sided right after the loss");
        // Agent 1 re-sends after retry_ticks; the new exchange makes both ends agree.
        let mut retried = false;
        for _ in 0..12 {
            p.step([&[], &[]], |_| true);
            retried |= p.out[0].events.iter().any(|e| {
                matches!(
                    e,
                    AgentEvent::Guard {
                        action: GuardAction::Retry,
                        ..
                    }
                )
            });
        }
        assert!(retried, "the unanswered request was sent again");
        for e in Estimator::BOTH {
            let (a, b) = p.held(e);
            assert_eq!(a.map(|x| -x), b, "{e:?}: H_12 = −H_21 again");
        }
    }

    #[test]
    fn continuous_mode_exchanges_every_tick_symmetrically() {
        let mut p = Pair::new(TriggerMode::Continuous);
        for _ in 0..5 {
            p.step([&[], &[]], |_| true);
            assert_eq!(
                p.out[0].messages.len(),
                2,
                "a sample per estimator per tick"
            );
        }
        let (a, b) = p.held(Estimator::Soc);
        assert_eq!(a.map(|x| -x), b);
    }

    /// With an apply delay D = 2, an update that arrives a tick late (at the tick
    /// both ends apply it) keeps the two ends' models, bounds, certificates and
    /// terms bit-equal, with no reset.
    #[test]
    fn with_an_apply_delay_a_late_update_keeps_both_ends_equal_without_a_reset() {
        let delayed = |id, peer| {
            let mut c = certified_config(id, peer);
            for e in [&mut c.power, &mut c.soc] {
                if let Some(p) = e.certified.as_mut() {
                    p.apply_delay = 2;
                }
            }
            c
        };
        let mut p = Pair::of(delayed(1, 2), delayed(2, 1));
        let edge = |a: &Agent, e| a.estimator(e).edges()[0].clone();
        let mut late: Vec<EdgeMessage> = Vec::new();
        let mut paired_ticks = 0;
        for tick in 0..40u64 {
            // Every other message of agent 1 arrives a tick late (at sent + 2,
            // the tick both ends apply it).
            let due: Vec<EdgeMessage> = std::mem::take(&mut late);
            let (now, later): (Vec<_>, Vec<_>) = p
                .in_flight
                .drain(..)
                .partition(|m| m.from == 2 || m.sent_tick % 2 == 1);
            late = later;
            p.in_flight = now.into_iter().chain(due).collect();
            p.step([&[], &[]], |_| true);
            for o in &p.out {
                assert!(
                    !o.events.iter().any(|e| matches!(
                        e,
                        AgentEvent::Guard {
                            action: GuardAction::Resync,
                            ..
                        }
                    )),
                    "tick {tick}: a reset: {:?}",
                    o.events
                );
            }
            for e in Estimator::BOTH {
                let (ea, eb) = (edge(&p.a, e), edge(&p.b, e));
                assert_eq!(ea.certified().paired(), eb.certified().paired());
                if !ea.certified().paired() {
                    continue;
                }
                paired_ticks += 1;
                assert_eq!(ea.certified().certificate(), eb.certified().certificate());
                assert_eq!(ea.coupling(), -eb.coupling(), "tick {tick} {e:?}");
                for d in 0..2 {
                    assert_eq!(ea.certified().model(d), eb.certified().model(d));
                    assert_eq!(ea.certified().bound(d), eb.certified().bound(d));
                }
            }
        }
        assert!(paired_ticks > 60, "{paired_ticks}");
    }

    /// A lost update, then a lost reset: the ends find out through the missing
    /// acknowledgement and the epoch the update carries, reset, and hold the same
    /// certified state again a few ticks later.
    #[test]
    fn a_certified_edge_recovers_from_a_lost_update_and_a_lost_reset() {
        let mut p = Pair::of(certified_config(1, 2), certified_config(2, 1));
        let power = |m: &EdgeMessage| m.estimator == Estimator::Power && m.from == 1;
        let mut resyncs = 0;
        let mut recertified = 0;
        let edge = |a: &Agent| a.estimator(Estimator::Power).edges()[0].clone();
        let mut back_at = None;
        for tick in 0..30u64 {
            // Tick 0: agent 1's first power update is lost. Its reset (sent at
            // tick 2, when the acknowledgement did not come) is lost too, but the
            // update sent with it arrives.
            let keep = |m: &EdgeMessage| {
                !(power(m)
                    && ((tick == 1 && matches!(m.payload, Payload::Update { .. }))
                        || (tick == 3 && matches!(m.payload, Payload::Reset { .. }))))
            };
            p.step([&[], &[]], keep);
            let (ea, eb) = (edge(&p.a), edge(&p.b));
            if tick >= 3
                && back_at.is_none()
                && ea.certified().paired()
                && eb.certified().paired()
                && ea.certified().certificate() == eb.certified().certificate()
            {
                back_at = Some(tick);
            }
            for o in &p.out {
                for e in &o.events {
                    match e {
                        AgentEvent::Guard {
                            action: GuardAction::Resync,
                            estimator: Estimator::Power,
                            ..
                        } => resyncs += 1,
                        AgentEvent::Recertified {
                            estimator: Estimator::Power,
                            ..
                        } => recertified += 1,
                        _ => {}
                    }
                }
            }
        }
        // Agent 2 learns of the lost reset from the epoch of the update at tick 3
        // and resets itself; both are paired again at tick 5 (waiting for agent 1's
        // retry of its reset, 3 ticks later, would take until tick 7).
        assert_eq!(back_at, Some(5));
        let (ea, eb) = (edge(&p.a), edge(&p.b));
        assert!(ea.certified().paired() && eb.certified().paired());
        assert_eq!(ea.certified().certificate(), eb.certified().certificate());
        assert_eq!(ea.coupling(), -eb.coupling());
        for d in 0..2 {
            assert_eq!(ea.certified().model(d), eb.certified().model(d));
            assert_eq!(ea.certified().bound(d), eb.certified().bound(d));
        }
        assert!(resyncs >= 2, "{resyncs} resyncs");
        assert!(recertified >= 1);
    }
}
