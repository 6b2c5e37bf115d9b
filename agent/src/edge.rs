//! One neighbour link of one estimator: the exchange protocol that makes the paper's
//! event trigger implementable.
//!
//! The coupling term h_ij needs both x̂_i and x̂_j, so an edge event is a two-way
//! exchange: the end whose trigger fires sends a [`Payload::Request`] with its
//! estimate, the other end answers with a [`Payload::Reply`] carrying its own, and
//! both compute the held term from the same pair and switch to it at the same
//! `apply_tick` (h_ij = −h_ji exactly, so Σ H_ij = 0 and the average tracking stays
//! exact). If both ends fire before seeing each other's request, the request of
//! the lower id stands and the higher id answers it. Between events each end
//! monitors eq. (10) with its own current estimate against the held pair.
//!
//! Time-triggered modes (continuous, periodic) need no handshake: both ends send a
//! [`Payload::Sample`] at the same scheduled tick and switch when the peer's
//! arrives. The node baseline broadcasts samples and couples linearly.

use crate::certified::CertifiedEdge;
use crate::config::{EstimatorConfig, Shared};
use crate::funnel::{coupling_term, inside_funnel, Funnel};
use crate::message::{AgentEvent, Cause, EdgeMessage, Estimator, GuardAction, Payload};
use crate::trigger::{self_trigger_interval, stable_hold_limit, EdgeTrigger};
use bess_config::{PeerModel, Protocol, SelfRule, TriggerMode};

/// The pair both ends agreed on and the coupling term computed from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    /// `h_ij(t_k)` in use by this end.
    pub h: f64,
    /// This end's estimate in the pair.
    pub own: f64,
    /// The peer's estimate in the pair.
    pub peer: f64,
    /// The peer's dx̂_j/dt when it sent its estimate (0 under the `hold` peer model).
    pub peer_rate: f64,
    /// Time at which the peer's estimate was taken.
    pub peer_time: f64,
}

impl Held {
    /// This end's model of the peer's current estimate: a first-order hold of the
    /// exchanged value (a zero-order hold when `peer_rate` is 0).
    pub fn peer_at(&self, t: f64) -> f64 {
        self.peer + self.peer_rate * (t - self.peer_time)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Outstanding {
    seq: u32,
    own: f64,
    sent_tick: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    apply_tick: u64,
    own: f64,
    peer: f64,
    peer_rate: f64,
    peer_time: f64,
    /// The replier's funnel before this pair, adopted by the requester (`None`:
    /// keep its own).
    adopt: Option<Option<Funnel>>,
}

/// Per-tick context handed to the edge by its estimator.
pub struct Tick<'a> {
    pub me: u32,
    pub tick: u64,
    pub time: f64,
    /// This agent's current estimate x̂_i for this estimator.
    pub estimate: f64,
    /// Its rate of change dx̂_i/dt over the last tick.
    pub rate: f64,
    pub out: &'a mut Vec<EdgeMessage>,
    pub events: &'a mut Vec<AgentEvent>,
}

impl Tick<'_> {
    fn send(&mut self, to: u32, estimator: Estimator, seq: u32, payload: Payload, cause: Cause) {
        self.out.push(EdgeMessage {
            from: self.me,
            to,
            estimator,
            seq,
            sent_tick: self.tick,
            payload,
            cause,
        });
    }
}

/// State of the link to one neighbour for one estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeLink {
    pub peer: u32,
    up: bool,
    funnel: Option<Funnel>,
    held: Option<Held>,
    outstanding: Option<Outstanding>,
    pending: Option<Pending>,
    /// Self trigger: tick of the next request (initiator only).
    next_request: Option<u64>,
    /// Time-triggered modes: this end's sample `(tick, value)` awaiting the peer's.
    own_sample: Option<(u64, f64)>,
    /// Node baseline: the peer's last broadcast x̄_j.
    pub(crate) peer_broadcast: Option<f64>,
    next_seq: u32,
    /// Last monitored h under the current held pair, for |dh̃/dt|.
    last_monitored: Option<f64>,
    /// Tick the link last came up; messages sent before it are stale and dropped.
    since: u64,
    /// The funnel guard asks for an exchange at the next tick.
    pub(crate) force_exchange: bool,
    /// Node baseline: the peer just (re)joined and needs this end's broadcast value.
    pub(crate) needs_greeting: bool,
    /// Certified protocol: the edge models both ends hold.
    pub(crate) cem: CertifiedEdge,
    /// Ideal trigger: why this tick's sample goes out (its event, or knowledge).
    ideal_cause: Cause,
}

impl EdgeLink {
    /// A link of `me` to `peer` that is up at t = 0 with its funnel started at
    /// t = 0 (configured ρ0).
    pub fn new(me: u32, peer: u32, cfg: &EstimatorConfig) -> EdgeLink {
        EdgeLink {
            peer,
            up: true,
            funnel: Some(Funnel::with(&cfg.params, cfg.params.rho0, 0.0)),
            held: None,
            outstanding: None,
            pending: None,
            next_request: None,
            own_sample: None,
            peer_broadcast: None,
            next_seq: 0,
            last_monitored: None,
            since: 0,
            force_exchange: false,
            needs_greeting: false,
            cem: CertifiedEdge::new(me, peer),
            ideal_cause: Cause::Knowledge,
        }
    }

    pub fn is_up(&self) -> bool {
        self.up
    }
    pub fn funnel(&self) -> Option<&Funnel> {
        self.funnel.as_ref()
    }
    pub fn held(&self) -> Option<&Held> {
        self.held.as_ref()
    }
    /// The coupling term this end applies now (0 without a held pair).
    pub fn coupling(&self) -> f64 {
        if !self.up {
            return 0.0;
        }
        if self.cem.paired() {
            return self.cem.coupling();
        }
        self.held.map_or(0.0, |h| h.h)
    }

    /// Certified protocol: the edge models (for tests and diagnostics).
    pub fn certified(&self) -> &CertifiedEdge {
        &self.cem
    }

    /// Sets the edge's funnel (a certified resync adopts the initiator's).
    pub(crate) fn set_funnel(&mut self, funnel: Option<Funnel>) {
        self.funnel = funnel;
    }

    /// Certified protocol: steps 1–2 of the tick on this edge (see
    /// [`CertifiedEdge::couple`]), against this edge's funnel.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn certified_couple(
        &mut self,
        kind: Estimator,
        tick: u64,
        (time, dt): (f64, f64),
        estimate: f64,
        params: &bess_config::EstimatorParams,
        c: &bess_config::CertifiedParams,
        events: &mut Vec<AgentEvent>,
    ) -> Option<f64> {
        self.cem.couple(
            self.peer,
            kind,
            tick,
            time,
            dt,
            estimate,
            &mut self.funnel,
            params,
            c,
            events,
        )
    }

    /// The link went down: drop held terms and the funnel (rejoin restarts it).
    pub fn down(&mut self, estimator: Estimator, events: &mut Vec<AgentEvent>) {
        if self.up {
            events.push(AgentEvent::EdgeDropped {
                peer: self.peer,
                estimator,
            });
        }
        self.clear();
        self.up = false;
    }

    /// The link came (back) up at `tick`: whatever this end held is discarded (a
    /// restarted peer knows nothing of it), messages sent before `tick` are dropped,
    /// and the edge rejoins through the handshake, which restarts the funnel.
    pub fn up(&mut self, tick: u64) {
        self.since = tick;
        self.clear();
        self.up = true;
        self.needs_greeting = true;
    }

    /// Forgets every exchange, held term and the funnel (the peer id and the
    /// sequence counter stay).
    fn clear(&mut self) {
        self.funnel = None;
        self.held = None;
        self.outstanding = None;
        self.pending = None;
        self.next_request = None;
        self.own_sample = None;
        self.peer_broadcast = None;
        self.last_monitored = None;
        self.force_exchange = false;
        self.needs_greeting = false;
        self.ideal_cause = Cause::Knowledge;
        self.cem.clear(self.since);
    }

    /// Opens an exchange: sends this end's estimate and waits for the reply.
    fn request(&mut self, ctx: &mut Tick, cfg: &EstimatorConfig, cause: Cause) {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        self.outstanding = Some(Outstanding {
            seq,
            own: ctx.estimate,
            sent_tick: ctx.tick,
        });
        self.next_request = None;
        ctx.send(
            self.peer,
            cfg.kind,
            seq,
            Payload::Request {
                value: ctx.estimate,
                rate: ctx.rate,
            },
            cause,
        );
    }

    fn initiator(&self, me: u32) -> bool {
        me < self.peer
    }

    /// Handles one message from the peer.
    pub fn receive(
        &mut self,
        msg: &EdgeMessage,
        ctx: &mut Tick,
        cfg: &EstimatorConfig,
        sh: &Shared,
    ) {
        if !self.up || msg.sent_tick < self.since {
            return;
        }
        match msg.payload {
            Payload::Request { value, rate } => {
                if let Some(o) = self.outstanding {
                    let peer_time = msg.sent_tick as f64 * sh.dt;
                    if o.sent_tick == msg.sent_tick {
                        // Both fired at the same tick: each end already holds the
                        // same pair, so both switch at the same tick, no reply.
                        self.outstanding = None;
                        self.pending = Some(Pending {
                            apply_tick: msg.sent_tick + 1 + sh.apply_lag,
                            own: o.own,
                            peer: value,
                            peer_rate: rate,
                            peer_time,
                            adopt: None,
                        });
                        return;
                    }
                    if self.initiator(ctx.me) {
                        return; // crossing requests: ours stands, the peer answers it
                    }
                }
                self.outstanding = None;
                let apply_tick = ctx.tick + sh.apply_lag;
                let (funnel_rho0, funnel_start) =
                    self.funnel.map_or((f64::NAN, 0.0), |f| (f.rho0, f.start));
                let reply = Payload::Reply {
                    value: ctx.estimate,
                    rate: ctx.rate,
                    apply_tick,
                    funnel_rho0,
                    funnel_start,
                };
                ctx.send(self.peer, cfg.kind, msg.seq, reply, Cause::Answer);
                self.pending = Some(Pending {
                    apply_tick,
                    own: ctx.estimate,
                    peer: value,
                    peer_rate: rate,
                    peer_time: msg.sent_tick as f64 * sh.dt,
                    adopt: None,
                });
            }
            Payload::Reply {
                value,
                rate,
                apply_tick,
                funnel_rho0,
                funnel_start,
            } => {
                if let Some(o) = self.outstanding.filter(|o| o.seq == msg.seq) {
                    self.outstanding = None;
                    let replier_funnel = (!funnel_rho0.is_nan())
                        .then(|| Funnel::with(&cfg.params, funnel_rho0, funnel_start));
                    self.pending = Some(Pending {
                        apply_tick,
                        own: o.own,
                        peer: value,
                        peer_rate: rate,
                        peer_time: msg.sent_tick as f64 * sh.dt,
                        adopt: Some(replier_funnel),
                    });
                }
            }
            // Certified protocol messages are handled by `CertifiedEdge`.
            Payload::Update { .. } | Payload::Reset { .. } | Payload::Ack { .. } => {}
            Payload::Sample { value } => match sh.mode {
                TriggerMode::Node => self.peer_broadcast = Some(value),
                _ => {
                    if let Some((_, own)) = self.own_sample.filter(|s| s.0 == msg.sent_tick) {
                        self.own_sample = None;
                        let pair = Pending {
                            apply_tick: msg.sent_tick + 1,
                            own,
                            peer: value,
                            peer_rate: 0.0,
                            peer_time: ctx.time,
                            adopt: None,
                        };
                        if sh.protocol != Protocol::Ideal || self.ideal_fires(&pair, ctx, cfg) {
                            self.settle(pair, ctx, cfg, sh);
                        }
                    }
                }
            },
        }
    }

    /// Ideal trigger: whether eq. (10) fires on this edge for the pair of the two
    /// current estimates (the first pair, a non-finite term and a pair outside the
    /// funnel always switch); records the cause of this tick's sample.
    fn ideal_fires(&mut self, pair: &Pending, ctx: &Tick, cfg: &EstimatorConfig) -> bool {
        let cause = match (self.held, self.funnel) {
            (Some(held), Some(funnel)) => {
                let delta = pair.own - pair.peer;
                let rho = funnel.rho(ctx.time);
                let now = coupling_term(delta, rho);
                let trigger = EdgeTrigger {
                    threshold: cfg.threshold,
                };
                if !now.is_finite() || !inside_funnel(delta / rho) {
                    Cause::Guard
                } else if trigger.fires(held.h, now, ctx.time - funnel.start) {
                    Cause::Trigger
                } else {
                    Cause::Knowledge
                }
            }
            _ => Cause::Startup,
        };
        self.ideal_cause = cause;
        cause != Cause::Knowledge
    }

    /// Switches to an agreed pair whose apply tick has come.
    pub fn apply_due(&mut self, ctx: &mut Tick, cfg: &EstimatorConfig, sh: &Shared) {
        if let Some(p) = self.pending.filter(|p| p.apply_tick <= ctx.tick) {
            self.pending = None;
            self.settle(p, ctx, cfg, sh);
        }
    }

    /// Computes the held term from an agreed pair (both ends do this with the same
    /// pair at the same tick), restarting the funnel on a rejoin or a violation.
    fn settle(&mut self, pair: Pending, ctx: &mut Tick, cfg: &EstimatorConfig, sh: &Shared) {
        let (own, peer) = (pair.own, pair.peer);
        if let Some(funnel) = pair.adopt {
            self.funnel = funnel;
        }
        let delta = own - peer;
        // Both ends evaluate the pair at the agreed apply tick, not when they happen
        // to settle it: a late reply then still gives exactly opposite terms.
        let t = pair.apply_tick as f64 * sh.dt;
        let restart_funnel = |ctx: &mut Tick| {
            let f = Funnel::restarted(&cfg.params, delta.abs(), t);
            ctx.events.push(AgentEvent::FunnelStarted {
                peer: self.peer,
                estimator: cfg.kind,
                rho0: f.rho0,
                start: t,
                restart: true,
            });
            f
        };
        let mut funnel = match self.funnel {
            Some(f) => f,
            None => restart_funnel(ctx),
        };
        let xi = delta / funnel.rho(t);
        if !inside_funnel(xi) {
            ctx.events.push(AgentEvent::FunnelViolation {
                peer: self.peer,
                estimator: cfg.kind,
                xi,
            });
            funnel = restart_funnel(ctx);
        }
        self.funnel = Some(funnel);
        let rho = funnel.rho(t);
        let peer_rate = match sh.peer_model {
            PeerModel::Hold => 0.0,
            PeerModel::Linear => pair.peer_rate,
        };
        self.held = Some(Held {
            h: coupling_term(delta, rho),
            own,
            peer,
            peer_rate,
            peer_time: pair.peer_time,
        });
        self.last_monitored = None;
        if sh.mode == TriggerMode::SelfTriggered && self.initiator(ctx.me) {
            let s = t - funnel.start;
            let h_bar = cfg.h_bar.unwrap_or(f64::INFINITY);
            let mut tau = self_trigger_interval(&cfg.threshold, h_bar, s);
            if sh.self_rule == SelfRule::Stable {
                let xi_bar = sh.xi_bar.max((delta / rho).abs());
                tau = tau.min(stable_hold_limit(
                    cfg.params.k,
                    sh.lambda_max,
                    xi_bar,
                    rho,
                    sh.stable_safety,
                ));
            }
            // The hold lasts from this tick to the next apply, which comes
            // 1 + apply_lag ticks after the request.
            // (`as` saturates: a tiny h̄ gives u64::MAX, i.e. no scheduled request.)
            let hold_ticks = (tau / sh.dt).floor() as u64;
            let wait = hold_ticks.saturating_sub(1 + sh.apply_lag).max(1);
            self.next_request = Some(ctx.tick.saturating_add(wait));
        }
    }

    /// Evaluates this end's trigger for the tick and sends what it decides.
    /// Returns the |dh̃/dt| observed since the previous tick (event modes).
    pub fn trigger(&mut self, ctx: &mut Tick, cfg: &EstimatorConfig, sh: &Shared) -> f64 {
        if !self.up {
            return 0.0;
        }
        match sh.mode {
            TriggerMode::Event if sh.protocol == Protocol::Ideal => {
                // Knowledge of the peer at every tick; this tick's sample is the
                // event when the trigger fired on receiving the last one.
                let cause = std::mem::replace(&mut self.ideal_cause, Cause::Knowledge);
                self.own_sample = Some((ctx.tick, ctx.estimate));
                let value = ctx.estimate;
                ctx.send(self.peer, cfg.kind, 0, Payload::Sample { value }, cause);
                0.0
            }
            TriggerMode::Continuous | TriggerMode::Periodic => {
                if ctx.tick.is_multiple_of(sh.period_ticks) {
                    self.own_sample = Some((ctx.tick, ctx.estimate));
                    let value = ctx.estimate;
                    ctx.send(
                        self.peer,
                        cfg.kind,
                        0,
                        Payload::Sample { value },
                        Cause::Trigger,
                    );
                }
                0.0
            }
            TriggerMode::Node => 0.0, // broadcasts are decided per node, see estimator
            TriggerMode::Event | TriggerMode::SelfTriggered => self.trigger_exchange(ctx, cfg, sh),
        }
    }

    fn trigger_exchange(&mut self, ctx: &mut Tick, cfg: &EstimatorConfig, sh: &Shared) -> f64 {
        // A request unanswered for `retry_ticks` was lost (or its peer was not there
        // yet): send it again with a fresh exchange number, so an edge never
        // deadlocks and a lost half of an exchange is repaired within that time.
        if let Some(o) = self.outstanding {
            if ctx.tick.saturating_sub(o.sent_tick) >= sh.retry_ticks {
                ctx.events.push(AgentEvent::Guard {
                    peer: self.peer,
                    estimator: cfg.kind,
                    action: GuardAction::Retry,
                });
                self.outstanding = None;
                self.request(ctx, cfg, Cause::Retry);
            }
            return 0.0;
        }
        if self.pending.is_some() {
            return 0.0;
        }
        let mut rate = 0.0;
        let mut cause = Cause::Trigger;
        let fire = match (self.held, self.funnel) {
            (Some(held), Some(funnel)) => {
                let rho = funnel.rho(ctx.time);
                let delta = ctx.estimate - held.peer_at(ctx.time);
                let monitored = coupling_term(delta, rho);
                let xi = delta / rho;
                if let Some(prev) = self.last_monitored {
                    rate = ((monitored - prev) / sh.dt).abs();
                }
                self.last_monitored = Some(monitored);
                let guard = !monitored.is_finite() || !inside_funnel(xi) || self.force_exchange;
                if guard {
                    let action = if self.force_exchange {
                        GuardAction::MarginExchange
                    } else {
                        GuardAction::ForcedTrigger
                    };
                    self.force_exchange = false;
                    ctx.events.push(AgentEvent::Guard {
                        peer: self.peer,
                        estimator: cfg.kind,
                        action,
                    });
                    cause = Cause::Guard;
                    true
                } else if sh.mode == TriggerMode::Event {
                    EdgeTrigger {
                        threshold: cfg.threshold,
                    }
                    .fires(held.h, monitored, ctx.time - funnel.start)
                } else {
                    self.next_request.is_some_and(|k| ctx.tick >= k)
                }
            }
            // No pair yet (start or rejoin): the lower id opens the exchange.
            _ => {
                cause = Cause::Startup;
                self.initiator(ctx.me)
            }
        };
        if fire {
            self.request(ctx, cfg, cause);
        }
        if rate.is_finite() {
            rate
        } else {
            0.0
        }
    }
}
