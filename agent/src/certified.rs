//! Certified edge models: the edge protocol of `protocol = "certified"`, in which
//! the funnel of eq. (9) is carried by a certificate both ends of an edge compute.
//!
//! Per undirected edge l = (low, high) and per estimator, both ends hold the same
//! pair of models of the two estimates: direction 0 models x̂_low, direction 1
//! models x̂_high, each with a value m, a rate r, a base term H0 and a bound β on
//! its error. Each tick k, at both ends:
//!
//! 1. **apply** the updates sent at k − D (D = 1 unless the links delay messages,
//!    see below): m ← v, r ← r, H0 ← the edge's term in the tail's S at k − D,
//!    β ← b (the prediction bound); a direction without an update takes β ← η, the
//!    threshold computed at k − 1;
//! 2. **couple**: μ = m_0 − m_1, ρ̃ = ρ(t) − β_0 − β_1, and the certificate
//!    `C = (|μ| + β_0 + β_1)/ρ(t)`. If C < 1 the term is H = h(μ; ρ̃) (low adds +H
//!    to its S, high adds −H); C ≥ 1 is a certificate failure, reported, and the
//!    funnel restarts around it at both ends;
//! 3. (the estimator integrates z with its S);
//! 4. **propagate** the models: m_d ← m_d + dt·(r_d − k·(H_{tail(d)}(k) − H0_d)),
//!    the edge-aware term being the change of this edge's part of the tail's ż,
//!    which both ends know; then η = σ(t+dt)·max(0, ρ(t+dt) − |m_0 − m_1|);
//! 5. **send**, at the tail only: an [`Payload::Update`] with the predicted estimate
//!    x̂_pred(k+1) = z(k+1) + x_pred(k+1) and its rate when
//!    |x̂_pred(k+1) − m_d(k+1)| + b ≥ η(k+1), and every tick until the pair is
//!    complete (start, link up, reset; with D > 1, whenever the last one has
//!    applied).
//!
//! **Delayed links** (D > 1: the scenario's link faults delay messages by up to
//! D − 1 ticks): both ends apply an update D ticks after it was sent, as if it had
//! been applied at sent + 1 and propagated since over the edge's terms of those
//! ticks (which both hold), so a message that is late by less than D keeps the
//! two ends' models equal instead of resetting the edge. A tail keeps one update
//! in flight at a time and sends when its model's error, extrapolated over the
//! D − 1 ticks beyond the next, reaches η; a fresh model's β is the margin share a
//! continuing one has (at least D²·b). This is not proven: the tail cannot see the
//! updates still in flight to it from its other neighbours, which move its
//! estimate meanwhile. Its own-error check below reports every tick where the
//! premise failed, so the certificate is claimed only where it held.
//!
//! Why it holds (assumptions: every update arrives the next tick; the one-tick
//! prediction error of the local signal is ≤ b; both ends compute bit for bit the
//! same): both ends hold the same state (by induction over ticks); the tail's model
//! error |x̂_tail − m_d| is ≤ β_d (an update sets it to the prediction error ≤ b,
//! otherwise the send rule kept it below η); so the true disagreement
//! δ = μ + e_0 − e_1 satisfies |δ| ≤ C·ρ, and C < 1 ⇒ |δ| < ρ. Both ends see the
//! same C, so a failure is never silent, and H_low = −H_high exactly (Σz decays
//! to 0 as in the paper's Phase C).
//!
//! What breaks the assumptions is detected and reported, never silent:
//! - the tail checks its own error every tick (`|x̂ − m_d| ≤ β_d`, the lemma the
//!   proof rests on); a miss (a prediction bound that did not hold, e.g. a
//!   realtime plant that applied an older setpoint) is reported as
//!   [`GuardAction::PredictionMissed`]: that tick's certificate is not proven;
//! - a lost update or acknowledgement (lossy links: every update is
//!   acknowledged), an update that arrives late, or an agent that skipped ticks
//!   leaves the two ends with different models: the end that sees it sends a
//!   [`Payload::Reset`] carrying its funnel and starts a new epoch; both ends clear
//!   the edge and rejoin through fresh updates ([`GuardAction::Resync`], then
//!   [`AgentEvent::Recertified`] with the ticks it took). Every update and
//!   acknowledgement carries its epoch, so a stale one is dropped and one of a
//!   newer epoch (its reset lost) resets again. Until the pair is back the edge is
//!   uncertified, and between the two ends' clears (one or two ticks, about D
//!   with an apply delay) H_low ≠
//!   −H_high: the Σz error this leaves decays with k_r, and the report counts
//!   these stretches.

use crate::funnel::{coupling_term, Funnel};
use crate::message::{AgentEvent, Cause, EdgeMessage, Estimator, GuardAction, Payload};
use bess_config::{CertifiedParams, EstimatorParams};

/// One direction's model of its tail's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Model {
    /// An update has been applied since the edge (re)started.
    known: bool,
    m: f64,
    r: f64,
    h0: f64,
    beta: f64,
    /// η for the next tick.
    eta: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Update {
    value: f64,
    rate: f64,
    sent_tick: u64,
    seq: u32,
}

/// How the edge's current state began, which decides which peer updates belong to
/// it: the initiator of a reset sends its first update with the reset, at the
/// epoch tick; the peer answers from the next tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// t = 0 or a link up: both ends start at the epoch and send then.
    Together,
    /// This end reset the edge at the epoch.
    Initiated,
    /// The peer reset it at the epoch; this end answers.
    Answered,
}

/// A reset whose peer has not answered with its update after this many ticks is
/// sent again (the reset or the answer was lost).
pub const RESYNC_RETRY_TICKS: u64 = 3;

/// The certified state of one edge for one estimator, identical at both ends.
#[derive(Debug, Clone, PartialEq)]
pub struct CertifiedEdge {
    me_low: bool,
    /// [0]: models x̂_low, [1]: models x̂_high.
    dirs: [Model; 2],
    /// H this tick, with the low end's sign (0 until the pair is complete).
    h: f64,
    own_sent: Option<Update>,
    incoming: Option<Update>,
    /// The tick the edge's current state began (t = 0, a link up, a reset): every
    /// update and acknowledgement carries it, so one of an older state is stale and
    /// one of a newer state says the peer reset the edge.
    epoch: u64,
    origin: Origin,
    /// This end must send a reset to the peer this tick.
    reset_to_send: bool,
    /// Sequence number of this end's next message on the edge.
    next_seq: u32,
    /// C of the last coupling step (`None` while the pair was incomplete).
    certificate: Option<f64>,
    /// Lossy links: this end's updates not acknowledged yet, (seq, tick by which
    /// the acknowledgement must have arrived).
    unacked: [Option<(u32, u64)>; 2],
    /// Lossy links: the peer update applied this tick, to acknowledge.
    ack_to_send: Option<u32>,
    /// Sent tick of the last peer update taken (a copy or an older one is a
    /// duplicate, not news).
    last_peer_update: Option<u64>,
    /// Tick of the reset that left the edge uncertified, until it pairs again.
    uncertified_since: Option<u64>,
    /// H of the last D ticks, oldest first (H(k − D) … H(k − 1) at tick k): an
    /// update applied D ticks after it was sent is propagated over them.
    h_hist: std::collections::VecDeque<f64>,
    /// This end's own model error x̂(k) − m(k) at the last coupling step.
    own_error: f64,
    /// The largest C computed on this edge so far (kept across resets): a larger
    /// one is reported as a [`AgentEvent::CertificateRecord`].
    record: f64,
}

impl CertifiedEdge {
    pub fn new(me: u32, peer: u32) -> CertifiedEdge {
        CertifiedEdge {
            me_low: me < peer,
            dirs: [Model::default(); 2],
            h: 0.0,
            own_sent: None,
            incoming: None,
            epoch: 0,
            origin: Origin::Together,
            reset_to_send: false,
            next_seq: 0,
            certificate: None,
            unacked: [None; 2],
            ack_to_send: None,
            last_peer_update: None,
            uncertified_since: None,
            h_hist: std::collections::VecDeque::new(),
            own_error: 0.0,
            record: 0.0,
        }
    }

    /// C of this tick's coupling step (before any restart it caused); `None`
    /// while the pair is incomplete.
    pub fn certificate(&self) -> Option<f64> {
        self.certificate
    }

    fn own(&self) -> usize {
        if self.me_low {
            0
        } else {
            1
        }
    }

    /// The edge's sign in direction d's tail's S: +1 for the low end, −1 for high.
    fn sign(d: usize) -> f64 {
        if d == 0 {
            1.0
        } else {
            -1.0
        }
    }

    /// The coupling term this end adds to its S.
    pub fn coupling(&self) -> f64 {
        Self::sign(self.own()) * self.h
    }

    /// Both directions are known: the edge couples and is certified.
    pub fn paired(&self) -> bool {
        self.dirs[0].known && self.dirs[1].known
    }

    /// The bound β of direction `d` this tick (0: low's model, 1: high's).
    pub fn bound(&self, d: usize) -> f64 {
        self.dirs[d].beta
    }

    /// The model value m of direction `d` this tick.
    pub fn model(&self, d: usize) -> f64 {
        self.dirs[d].m
    }

    /// Forgets both models: the link came up (or went down) at `epoch`, and both
    /// ends start again together.
    pub fn clear(&mut self, epoch: u64) {
        self.clear_to(epoch, Origin::Together);
    }

    fn clear_to(&mut self, epoch: u64, origin: Origin) {
        let (seq, record) = (self.next_seq, self.record);
        let me_low = self.me_low;
        *self = CertifiedEdge {
            epoch,
            origin,
            next_seq: seq,
            record,
            ..CertifiedEdge::new(0, 0)
        };
        self.me_low = me_low;
    }

    /// A reset with epoch `epoch`, seen at `tick`: cleared, and uncertified from
    /// then (kept across a second reset before the pair completes).
    fn clear_for_reset(&mut self, epoch: u64, origin: Origin, tick: u64) {
        let since = self.uncertified_since.unwrap_or(tick);
        self.clear_to(epoch, origin);
        self.uncertified_since = Some(since);
    }

    /// Whether a peer update sent at `sent` with epoch `epoch` belongs to the
    /// current state.
    fn current(&self, epoch: u64, sent: u64) -> bool {
        epoch == self.epoch
            && match self.origin {
                Origin::Initiated => sent > epoch,
                Origin::Together | Origin::Answered => sent >= epoch,
            }
    }

    /// Handles the peer's messages of this tick (those of `inbox` from `peer` for
    /// `kind`); resets go before updates, so a reset and the update sent with it
    /// are taken in that order. A copy of an update already taken and anything of
    /// an older epoch are dropped. A late update or reset, an update of a newer
    /// epoch (the peer's reset did not arrive), a missing acknowledgement (lossy
    /// links) or an unanswered reset resets the edge. Returns whether this end
    /// reset the edge and, when it answered the peer's reset, the funnel to adopt.
    pub fn receive(
        &mut self,
        inbox: &[EdgeMessage],
        peer: u32,
        kind: Estimator,
        tick: u64,
        params: &EstimatorParams,
        c: &CertifiedParams,
    ) -> (bool, Option<Option<Funnel>>) {
        let mut adopt = None;
        let msgs = || {
            inbox
                .iter()
                .filter(move |m| m.from == peer && m.estimator == kind)
        };
        let mut reset = false;
        for msg in msgs() {
            let Payload::Reset {
                funnel_rho0,
                funnel_start,
            } = msg.payload
            else {
                continue;
            };
            let at = msg.sent_tick;
            let answer = match at.cmp(&self.epoch) {
                std::cmp::Ordering::Less => false, // stale
                // A crossed reset (both ends reset at the same tick): the low end
                // stays the initiator, the high end answers it, taking the low
                // end's update sent with it. A second copy of the one answered is
                // ignored.
                std::cmp::Ordering::Equal => match self.origin {
                    Origin::Initiated => !self.me_low,
                    Origin::Answered => false,
                    Origin::Together => true,
                },
                std::cmp::Ordering::Greater => true,
            };
            if !answer {
                continue;
            }
            reset = true;
            if at.saturating_add(c.delay()) < tick {
                // Late: its initiator applied its own update at `at + D` already.
                self.start_reset(tick);
                return (true, None);
            }
            self.clear_for_reset(at, Origin::Answered, tick);
            adopt = Some(
                (!funnel_rho0.is_nan()).then(|| Funnel::with(params, funnel_rho0, funnel_start)),
            );
        }
        for msg in msgs() {
            match msg.payload {
                Payload::Update { value, rate, epoch } => {
                    if epoch > self.epoch {
                        // The peer reset the edge and its reset did not get here.
                        self.start_reset(tick);
                        return (true, adopt);
                    }
                    if !self.current(epoch, msg.sent_tick)
                        || self.last_peer_update.is_some_and(|l| msg.sent_tick <= l)
                    {
                        continue; // stale, or a duplicate
                    }
                    let due = msg.sent_tick.saturating_add(c.delay());
                    if due >= tick && self.incoming.is_some() {
                        // A second update in flight: its sender keeps one at a time.
                        self.start_reset(tick);
                        return (true, adopt);
                    }
                    if due >= tick {
                        self.last_peer_update = Some(msg.sent_tick);
                        self.incoming = Some(Update {
                            value,
                            rate,
                            sent_tick: msg.sent_tick,
                            seq: msg.seq,
                        });
                    } else {
                        // Applied by its sender at sent + D, not here: the models differ.
                        self.start_reset(tick);
                        return (true, adopt);
                    }
                }
                Payload::Ack { epoch } if epoch == self.epoch => {
                    for slot in &mut self.unacked {
                        if slot.is_some_and(|(seq, _)| seq == msg.seq) {
                            *slot = None;
                        }
                    }
                }
                _ => {}
            }
        }
        let lost = c.acknowledged && self.unacked.iter().flatten().any(|&(_, due)| due <= tick);
        let unanswered = self.origin == Origin::Initiated
            && !self.dirs[1 - self.own()].known
            && tick >= self.epoch + RESYNC_RETRY_TICKS + 2 * (c.delay() - 1);
        if lost || unanswered {
            self.start_reset(tick);
            reset = true;
        }
        (reset, adopt)
    }

    /// This end resets the edge (a new epoch, this tick) and tells the peer.
    pub fn start_reset(&mut self, tick: u64) {
        self.clear_for_reset(tick, Origin::Initiated, tick);
        self.reset_to_send = true;
    }

    /// Steps 1–2: applies this tick's updates and evaluates the coupling and the
    /// certificate C (returned; `None` while the pair is incomplete) against `funnel` (restarted here, around the certified spread,
    /// on a failure or when the edge has none). `own_estimate` is this end's x̂(k),
    /// for the own-error check of the proof's lemma.
    #[allow(clippy::too_many_arguments)]
    pub fn couple(
        &mut self,
        peer: u32,
        kind: Estimator,
        tick: u64,
        time: f64,
        dt: f64,
        own_estimate: f64,
        funnel: &mut Option<Funnel>,
        params: &EstimatorParams,
        c: &CertifiedParams,
        events: &mut Vec<AgentEvent>,
    ) -> Option<f64> {
        // Around the certified spread |μ| + β_0 + β_1, so the first certificate
        // after a restart is ≤ 1/RESTART_MARGIN.
        let restart = |spread: f64, events: &mut Vec<AgentEvent>| {
            let f = Funnel::restarted(params, spread, time);
            events.push(AgentEvent::FunnelStarted {
                peer,
                estimator: kind,
                rho0: f.rho0,
                start: time,
                restart: true,
            });
            f
        };
        let delay = c.delay();
        self.h_hist.push_back(self.h);
        while self.h_hist.len() > delay as usize {
            self.h_hist.pop_front();
        }
        while self.h_hist.len() < delay as usize {
            self.h_hist.push_front(0.0);
        }
        let own = self.own();
        let due = |u: &mut Update| u.sent_tick.saturating_add(delay) == tick;
        let updates = [
            (own, self.own_sent.take_if(due)),
            (1 - own, self.incoming.take_if(due)),
        ];
        let was_paired = self.paired();
        let mut applied = [false; 2];
        for (d, u) in updates {
            let dir = &mut self.dirs[d];
            applied[d] = u.is_some();
            match u {
                Some(u) => {
                    if d != own && c.acknowledged {
                        self.ack_to_send = Some(u.seq);
                    }
                    let fresh = if dir.known { c.bound } else { c.first_bound };
                    // Sent D ticks ago: its bound grows with D² (a linear
                    // prediction's error), and is never tighter than η.
                    dir.beta = if delay == 1 {
                        fresh
                    } else {
                        (fresh * (delay * delay) as f64).max(dir.eta)
                    };
                    dir.known = true;
                    // As if applied at sent + 1 and propagated since (step 4 over
                    // the edge's terms of those ticks, which both ends hold).
                    let sign = Self::sign(d);
                    let h0 = sign * self.h_hist[0];
                    let mut m = u.value;
                    for &h in self.h_hist.iter().skip(1) {
                        m += dt * (u.rate - params.k * (sign * h - h0));
                    }
                    dir.m = m;
                    dir.r = u.rate;
                    dir.h0 = h0;
                }
                None => dir.beta = dir.eta,
            }
        }
        // D > 1: a fresh model has drifted over D − 1 ticks before it applies, and
        // one applied before the pair completed has had no η yet: each gets the
        // margin share a continuing model has (both ends compute it).
        if let (true, Some(f)) = (delay > 1 && self.paired(), funnel.as_ref()) {
            let margin = f.rho(time) - (self.dirs[0].m - self.dirs[1].m).abs();
            let budget = c.sigma(time - f.start) * margin.max(0.0);
            for (dir, fresh) in self.dirs.iter_mut().zip(applied) {
                if fresh || !was_paired {
                    dir.beta = dir.beta.max(budget);
                }
            }
        }
        if !self.paired() {
            self.h = 0.0;
            self.certificate = None;
            return None;
        }
        if let Some(since) = self.uncertified_since.take() {
            events.push(AgentEvent::Recertified {
                peer,
                estimator: kind,
                after_ticks: tick.saturating_sub(since),
            });
        }
        let own_dir = self.dirs[own];
        self.own_error = own_estimate - own_dir.m;
        if self.own_error.abs() > own_dir.beta {
            events.push(AgentEvent::Guard {
                peer,
                estimator: kind,
                action: GuardAction::PredictionMissed,
            });
        }
        let mu = self.dirs[0].m - self.dirs[1].m;
        let spread = mu.abs() + self.dirs[0].beta + self.dirs[1].beta;
        let f = match *funnel {
            Some(f) => f,
            None => restart(spread, events),
        };
        let certificate = spread / f.rho(time);
        self.certificate = Some(certificate);
        if certificate > self.record {
            self.record = certificate;
            events.push(AgentEvent::CertificateRecord {
                peer,
                estimator: kind,
                certificate,
            });
        }
        // C < 1 and |μ| < ρ̃ are the same condition up to one rounding: a failure
        // is either, so H is finite exactly when the certificate holds.
        let inside = mu.abs() < (f.rho(time) - self.dirs[0].beta) - self.dirs[1].beta;
        let f = if certificate < 1.0 && inside {
            f
        } else {
            events.push(AgentEvent::CertificateFailed {
                peer,
                estimator: kind,
                certificate,
            });
            restart(spread, events)
        };
        *funnel = Some(f);
        let rho = f.rho(time);
        let rho_reduced = (rho - self.dirs[0].beta) - self.dirs[1].beta;
        self.h = if mu.abs() < rho_reduced {
            coupling_term(mu, rho_reduced)
        } else {
            0.0 // unreachable after the restart above (ρ0 ≥ 1.5·spread)
        };
        Some(certificate)
    }

    /// Step 4: propagates both models over the tick and sets η for the next one.
    pub fn propagate(
        &mut self,
        k: f64,
        dt: f64,
        next_time: f64,
        funnel: Option<&Funnel>,
        c: &CertifiedParams,
    ) {
        let h = self.h;
        for (d, dir) in self.dirs.iter_mut().enumerate() {
            if dir.known {
                dir.m += dt * (dir.r - k * (Self::sign(d) * h - dir.h0));
            }
        }
        let eta = match (self.paired(), funnel) {
            (true, Some(f)) => {
                let margin = f.rho(next_time) - (self.dirs[0].m - self.dirs[1].m).abs();
                c.sigma(next_time - f.start) * margin.max(0.0)
            }
            _ => 0.0,
        };
        for dir in &mut self.dirs {
            dir.eta = eta;
        }
    }

    /// Step 5, at this end only: the reset it owes the peer, and the update of its
    /// own direction when the own-error rule (or an unknown direction) asks for it.
    #[allow(clippy::too_many_arguments)]
    pub fn publish(
        &mut self,
        me: u32,
        peer: u32,
        kind: Estimator,
        tick: u64,
        predicted: f64,
        rate: f64,
        funnel: Option<&Funnel>,
        c: &CertifiedParams,
        out: &mut Vec<EdgeMessage>,
    ) {
        let mut send = |payload, seq, cause| {
            out.push(EdgeMessage {
                from: me,
                to: peer,
                estimator: kind,
                seq,
                sent_tick: tick,
                payload,
                cause,
            })
        };
        if std::mem::take(&mut self.reset_to_send) {
            let (funnel_rho0, funnel_start) = funnel.map_or((f64::NAN, 0.0), |f| (f.rho0, f.start));
            send(
                Payload::Reset {
                    funnel_rho0,
                    funnel_start,
                },
                self.next_seq,
                Cause::Resync,
            );
        }
        if let Some(seq) = self.ack_to_send.take() {
            send(Payload::Ack { epoch: self.epoch }, seq, Cause::Answer);
        }
        // Until the pair is complete there is no η to keep within: the own model
        // is renewed every tick, so at pairing both directions hold a fresh update
        // and a bound b (one extra update per start or reset at most).
        let dir = self.dirs[self.own()];
        let startup = !self.paired();
        // An update applies D ticks after it is sent, and one is in flight at a
        // time: the model in force must last until then, so its error's growth
        // over the last tick is extrapolated over the D − 1 ticks beyond the next.
        let delay = c.delay();
        let error = predicted - dir.m;
        let growth = if delay > 1 {
            (delay - 1) as f64 * (error - self.own_error).abs()
        } else {
            0.0
        };
        let fire =
            self.own_sent.is_none() && (startup || error.abs() + c.bound + growth >= dir.eta);
        if fire {
            let seq = self.next_seq;
            self.next_seq = self.next_seq.wrapping_add(1);
            send(
                Payload::Update {
                    value: predicted,
                    rate,
                    epoch: self.epoch,
                },
                seq,
                if startup {
                    Cause::Startup
                } else {
                    Cause::Trigger
                },
            );
            self.own_sent = Some(Update {
                value: predicted,
                rate,
                sent_tick: tick,
                seq,
            });
            if c.acknowledged {
                // Applied by the peer at tick + D, acknowledged then, here by + 2D.
                // At most one is outstanding here: an overdue one reset the edge
                // in this tick's receive.
                let slot = if self.unacked[0].is_none() { 0 } else { 1 };
                debug_assert!(self.unacked[slot].is_none(), "two updates outstanding");
                self.unacked[slot] = Some((seq, tick + 2 * delay));
            }
        }
    }
}
