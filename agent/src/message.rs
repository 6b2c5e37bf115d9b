//! What agents exchange and report. These are the pure-logic types; the runtime maps
//! them onto fixed-size shared-memory payloads without changing their meaning.

/// Which of the two estimators a message or event belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Estimator {
    /// Power-sharing estimator, eq. (9a)-(9b): P̂_a,i tracks D_a.
    Power = 0,
    /// SoC-balance estimator, eq. (9c)-(9d): Ê_a,i tracks E_a.
    Soc = 1,
}

impl Estimator {
    pub const BOTH: [Estimator; 2] = [Estimator::Power, Estimator::Soc];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Power => "power",
            Estimator::Soc => "soc",
        }
    }
}

/// The content of one edge message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Payload {
    /// Event/self modes: "my trigger fired; here is my estimate, answer with yours".
    /// `rate` is the sender's dx̂/dt, used only to monitor (10) between events.
    Request { value: f64, rate: f64 },
    /// Answer to request `seq`: the replier's estimate; both ends switch to the held
    /// term computed from the same pair at `apply_tick`. `funnel_rho0`/`funnel_start`
    /// carry the replier's funnel before this pair (ρ0 NaN: none), which the
    /// requester adopts, so both ends decide any funnel restart from the same state
    /// even after a lost message made them diverge.
    Reply {
        value: f64,
        rate: f64,
        apply_tick: u64,
        funnel_rho0: f64,
        funnel_start: f64,
    },
    /// Continuous/periodic modes: both ends send their estimate at the same tick and
    /// switch on receipt. Node mode: a broadcast of the sender's estimate.
    Sample { value: f64 },
    /// Certified protocol: the sender's predicted estimate x̂(k+1) and its rate,
    /// applied by both ends at the next tick as the model of the sender's estimate;
    /// `epoch` is the tick the edge's current state began (t = 0, link up, reset).
    Update { value: f64, rate: f64, epoch: u64 },
    /// Certified protocol: the two ends' models of this edge differ (a late update,
    /// a skipped tick): both clear the edge and rejoin through fresh updates. It
    /// carries the sender's funnel (ρ0 NaN: none), which the receiver adopts, so
    /// the edge keeps one funnel across the resync.
    Reset { funnel_rho0: f64, funnel_start: f64 },
    /// Certified protocol on lossy links: update `seq` of `epoch` was applied by
    /// the receiver.
    Ack { epoch: u64 },
}

/// Why a message went on the wire. The report counts trigger decisions apart from
/// the rest of a protocol's traffic: inter-event times (the Zeno check) are of
/// trigger decisions only, so a retry, an answer or a duplicate never shortens them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum Cause {
    /// Not stated by the sender (an external agent that leaves the byte 0, or a log
    /// written before causes were recorded): counted as a trigger decision, as
    /// every message was before.
    #[default]
    Unstated,
    /// The trigger rule fired: eq. (10) (exchange, ideal), the certified own-error
    /// rule, the node trigger, or a time-triggered schedule (continuous, periodic,
    /// self).
    Trigger,
    /// The funnel guard forced an exchange (exchange protocol).
    Guard,
    /// Start-up or rejoin: the first exchange of an edge, a certified update while
    /// the pair is incomplete, a node greeting.
    Startup,
    /// The protocol's answer to the peer: an exchange reply, a certified
    /// acknowledgement.
    Answer,
    /// An exchange request sent again after going unanswered.
    Retry,
    /// A certified reset (a late or lost message, skipped ticks).
    Resync,
    /// The ideal trigger's continuous knowledge of the peer's estimate: a sample
    /// every tick, which the yardstick assumes for free (it is what makes it not
    /// implementable as an intermittent protocol).
    Knowledge,
}

impl Cause {
    pub const ALL: [Cause; 8] = [
        Cause::Unstated,
        Cause::Trigger,
        Cause::Guard,
        Cause::Startup,
        Cause::Answer,
        Cause::Retry,
        Cause::Resync,
        Cause::Knowledge,
    ];
    /// The one spelling used in reports and CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Cause::Unstated => "unstated",
            Cause::Trigger => "trigger",
            Cause::Guard => "guard",
            Cause::Startup => "startup",
            Cause::Answer => "answer",
            Cause::Retry => "retry",
            Cause::Resync => "resync",
            Cause::Knowledge => "knowledge",
        }
    }
    /// Whether the sender's trigger rules decided it (what inter-event times and
    /// event counts are of).
    pub fn is_decision(self) -> bool {
        matches!(self, Cause::Trigger | Cause::Guard | Cause::Unstated)
    }
}

/// One message on a directed edge `from → to` for one estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeMessage {
    pub from: u32,
    pub to: u32,
    pub estimator: Estimator,
    /// Exchange number on this edge, chosen by the requester, echoed by the reply.
    pub seq: u32,
    /// Tick at which the sender produced it (delivered and applied at a later tick).
    pub sent_tick: u64,
    pub payload: Payload,
    /// Why it was sent (reporting only: no receiver looks at it).
    pub cause: Cause,
}

impl EdgeMessage {
    /// Canonical processing order, so results never depend on arrival order.
    pub fn order_key(&self) -> (u64, u32, Estimator, u32, u8) {
        let kind = match self.payload {
            Payload::Request { .. } => 0,
            Payload::Reply { .. } => 1,
            Payload::Sample { .. } => 2,
            Payload::Update { .. } => 3,
            Payload::Reset { .. } => 4,
            Payload::Ack { .. } => 5,
        };
        (self.sent_tick, self.from, self.estimator, self.seq, kind)
    }
}

/// A change of this agent's links, delivered with the tick's measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkChange {
    /// The link to `peer` is gone: drop its held terms and funnel.
    Down { peer: u32 },
    /// The link to `peer` is back: rejoin through the funnel-restart handshake.
    Up { peer: u32 },
}

/// Why the funnel guard acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardAction {
    /// The locally monitored h was non-finite or |ξ| ≥ 1: a trigger was forced.
    ForcedTrigger,
    /// A tick's integration step would move a monitored ξ past half its remaining
    /// margin, so an exchange is forced at the next tick. (Splitting the step cannot
    /// help: the coupling is held over the tick, which RK4 integrates exactly; only a
    /// fresh pair can.)
    MarginExchange,
    /// A request went unanswered for `retry_ticks` and was sent again (lost
    /// message, or a peer that was not up yet).
    Retry,
    /// Certified protocol: this end's model error exceeded its bound β (the
    /// prediction bound b did not hold): this tick's certificate is not proven.
    PredictionMissed,
    /// Certified protocol: the edge's two ends held different models (a late
    /// update or skipped ticks); both cleared it and rejoin (uncertified meanwhile).
    Resync,
}

/// Something an agent reports about its own run (rare; not per tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AgentEvent {
    /// The funnel of edge (self, peer) (re)started: ρ(t) = (ρ0 − ρ∞)e^{−λ(t−start)} + ρ∞.
    FunnelStarted {
        peer: u32,
        estimator: Estimator,
        rho0: f64,
        start: f64,
        restart: bool,
    },
    /// The edge to `peer` was dropped (link down / isolation / peer dead).
    EdgeDropped { peer: u32, estimator: Estimator },
    /// An exchanged pair had |ξ| ≥ 1: the funnel was left. The funnel is restarted
    /// around the measured disagreement so T stays defined; never silent.
    FunnelViolation {
        peer: u32,
        estimator: Estimator,
        xi: f64,
    },
    /// Certified protocol: the certificate C = (|μ| + β_ij + β_ji)/ρ reached 1, so
    /// the funnel is no longer proven on this edge; both ends see it at the same
    /// tick and restart the funnel around it. Never silent.
    CertificateFailed {
        peer: u32,
        estimator: Estimator,
        certificate: f64,
    },
    /// Certified protocol: the largest certificate this end has computed on the
    /// edge rose to `certificate` (a new record; rare: 12 on all of Case 1 at one
    /// end of each edge),
    /// so the report has every edge's exact largest C from events alone.
    CertificateRecord {
        peer: u32,
        estimator: Estimator,
        certificate: f64,
    },
    /// Certified protocol: the edge is certified again after a reset, which left
    /// it uncertified for `after_ticks` ticks.
    Recertified {
        peer: u32,
        estimator: Estimator,
        after_ticks: u64,
    },
    Guard {
        peer: u32,
        estimator: Estimator,
        action: GuardAction,
    },
    /// The transport injected a fault into a message to `peer` (lossy link):
    /// `copies` 0 = dropped, 2 = duplicated; `delay_ticks` extra delay.
    LinkFault {
        peer: u32,
        estimator: Estimator,
        copies: u8,
        delay_ticks: u64,
    },
}
