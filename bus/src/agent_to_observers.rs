//! Agent → observers: per-step telemetry (with the edge messages each step applied,
//! so a replay can feed every step exactly its inputs) and agent events (funnel
//! starts, drops, violations, guard actions, link faults; their conversion from
//! and to the agent's own events is `bess-agent-wire`'s).

use crate::header::{has_header, HasHeader, Header};
use iceoryx2::prelude::*;

crate::message! { "bess_hil::AppliedRef", "bess_hil/AppliedRef",
    /// One edge message an agent applied at a tick, identified as logged on the wire.
    pub struct AppliedRef {
        pub from: u32,
        pub exchange: u32,
        /// The tick it went on the wire (its header tick).
        pub wire_tick: u64,
        pub estimator: u8,
        /// An [`crate::EdgeKind`].
        pub kind: u8,
        #[serde(skip)]
        pub _reserved: [u8; 6],
    }
}

/// Applied-message refs per telemetry sample; more go into further samples.
pub const APPLIED_PER_SAMPLE: usize = 16;

crate::message! { "bess_hil::Telemetry", "bess_hil/msg/Telemetry",
    /// Agent → observers, every tick: per-step telemetry and the edge messages the step
    /// applied (so a replay can feed each step exactly its inputs).
    pub struct TelemetryMsg {
        pub header: Header,
        /// Largest local |x̂_i − x̂_j(held)|/ρ per estimator.
        pub local_funnel_ratio: [f64; 2],
        /// Wall time of the step, ns (0 in continuation samples).
        pub compute_ns: u64,
        /// Index of this sample among the tick's telemetry samples.
        pub part: u32,
        pub applied_count: u32,
        pub applied: [AppliedRef; APPLIED_PER_SAMPLE],
    }
}

/// What an [`AgentEventMsg`] reports (its `kind` byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum AgentEventKind {
    FunnelStarted = 0,
    EdgeDropped = 1,
    FunnelViolation = 2,
    /// Guard: a forced trigger.
    ForcedTrigger = 3,
    /// Guard: a margin exchange.
    MarginExchange = 4,
    /// Guard: an exchange retried.
    Retry = 5,
    /// A lossy link dropped, duplicated or delayed a message.
    LinkFault = 6,
    /// Certified protocol: C ≥ 1 on an edge (`a` = C).
    CertificateFailed = 7,
    /// Guard, certified protocol: a model error exceeded its bound β.
    PredictionMissed = 8,
    /// Guard, certified protocol: the edge was reset (late update, skipped ticks).
    Resync = 9,
    /// Certified protocol: certified again after a reset (`a` = ticks uncertified).
    Recertified = 10,
    /// Certified protocol: the edge's largest C so far rose (`a` = C).
    CertificateRecord = 11,
}

crate::kind_codes!(
    AgentEventKind: FunnelStarted,
    EdgeDropped,
    FunnelViolation,
    ForcedTrigger,
    MarginExchange,
    Retry,
    LinkFault,
    CertificateFailed,
    PredictionMissed,
    Resync,
    Recertified,
    CertificateRecord,
);

crate::message! { "bess_hil::AgentEvent", "bess_hil/msg/AgentEvent",
    /// Agent → observers: one agent event.
    pub struct AgentEventMsg {
        pub header: Header,
        pub peer: u32,
        /// An [`AgentEventKind`].
        pub kind: u8,
        pub estimator: u8,
        /// Funnel started: 1 if a restart. Link fault: the copies delivered.
        pub restart: u8,
        #[serde(skip)]
        pub _reserved: u8,
        /// ρ0 (funnel started), ξ (violation) or the delay in ticks (link fault).
        pub a: f64,
        /// Funnel start time.
        pub b: f64,
    }
}

has_header!(TelemetryMsg, AgentEventMsg);
