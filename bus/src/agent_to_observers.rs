//! Agent → observers: per-step telemetry (with the edge messages each step applied,
//! so a replay can feed every step exactly its inputs) and agent events (funnel
//! starts, drops, violations, guard actions, link faults), with their conversion
//! from and to the pure [`bess_agent::AgentEvent`].

use crate::agent_to_agent::{estimator_code, estimator_of};
use crate::header::{has_header, HasHeader, Header};
use crate::CodeError;
use bess_agent::{AgentEvent, GuardAction};
use iceoryx2::prelude::*;

/// One edge message an agent applied at a tick, identified as logged on the wire.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::AppliedRef")]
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

/// Applied-message refs per telemetry sample; more go into further samples.
pub const APPLIED_PER_SAMPLE: usize = 16;

/// Agent → observers, every tick: per-step telemetry and the edge messages the step
/// applied (so a replay can feed each step exactly its inputs).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Telemetry")]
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

/// Agent → observers: one [`bess_agent::AgentEvent`].
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::AgentEvent")]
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

has_header!(TelemetryMsg, AgentEventMsg);

impl AgentEventMsg {
    pub fn from_event(e: &AgentEvent, header: Header) -> AgentEventMsg {
        use AgentEvent::*;
        let base = AgentEventMsg {
            header,
            ..Default::default()
        };
        let (peer, estimator, kind) = match *e {
            FunnelStarted {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::FunnelStarted),
            EdgeDropped { peer, estimator } => (peer, estimator, AgentEventKind::EdgeDropped),
            FunnelViolation {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::FunnelViolation),
            CertificateFailed {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::CertificateFailed),
            Recertified {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::Recertified),
            CertificateRecord {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::CertificateRecord),
            Guard {
                peer,
                estimator,
                action,
            } => (
                peer,
                estimator,
                match action {
                    GuardAction::ForcedTrigger => AgentEventKind::ForcedTrigger,
                    GuardAction::MarginExchange => AgentEventKind::MarginExchange,
                    GuardAction::Retry => AgentEventKind::Retry,
                    GuardAction::PredictionMissed => AgentEventKind::PredictionMissed,
                    GuardAction::Resync => AgentEventKind::Resync,
                },
            ),
            LinkFault {
                peer, estimator, ..
            } => (peer, estimator, AgentEventKind::LinkFault),
        };
        let base = AgentEventMsg {
            peer,
            kind: kind as u8,
            estimator: estimator_code(estimator),
            ..base
        };
        match *e {
            FunnelStarted {
                rho0,
                start,
                restart,
                ..
            } => AgentEventMsg {
                restart: restart as u8,
                a: rho0,
                b: start,
                ..base
            },
            FunnelViolation { xi, .. } => AgentEventMsg { a: xi, ..base },
            CertificateFailed { certificate, .. } | CertificateRecord { certificate, .. } => {
                AgentEventMsg {
                    a: certificate,
                    ..base
                }
            }
            Recertified { after_ticks, .. } => AgentEventMsg {
                a: after_ticks as f64,
                ..base
            },
            LinkFault {
                copies,
                delay_ticks,
                ..
            } => AgentEventMsg {
                restart: copies,
                a: delay_ticks as f64,
                ..base
            },
            EdgeDropped { .. } | Guard { .. } => base,
        }
    }

    /// The pure event; an unknown kind or estimator code is an error.
    pub fn to_event(&self) -> Result<AgentEvent, CodeError> {
        use AgentEvent::*;
        let (peer, estimator) = (self.peer, estimator_of(self.estimator)?);
        let guard = |action| Guard {
            peer,
            estimator,
            action,
        };
        Ok(match AgentEventKind::try_from(self.kind)? {
            AgentEventKind::FunnelStarted => FunnelStarted {
                peer,
                estimator,
                rho0: self.a,
                start: self.b,
                restart: self.restart != 0,
            },
            AgentEventKind::EdgeDropped => EdgeDropped { peer, estimator },
            AgentEventKind::FunnelViolation => FunnelViolation {
                peer,
                estimator,
                xi: self.a,
            },
            AgentEventKind::ForcedTrigger => guard(GuardAction::ForcedTrigger),
            AgentEventKind::MarginExchange => guard(GuardAction::MarginExchange),
            AgentEventKind::Retry => guard(GuardAction::Retry),
            AgentEventKind::CertificateFailed => CertificateFailed {
                peer,
                estimator,
                certificate: self.a,
            },
            AgentEventKind::PredictionMissed => guard(GuardAction::PredictionMissed),
            AgentEventKind::Resync => guard(GuardAction::Resync),
            AgentEventKind::CertificateRecord => CertificateRecord {
                peer,
                estimator,
                certificate: self.a,
            },
            AgentEventKind::Recertified => Recertified {
                peer,
                estimator,
                after_ticks: self.a as u64,
            },
            AgentEventKind::LinkFault => LinkFault {
                peer,
                estimator,
                copies: self.restart,
                delay_ticks: self.a as u64,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bess_agent::Estimator;

    #[test]
    fn agent_events_round_trip() {
        let events = [
            AgentEvent::FunnelStarted {
                peer: 2,
                estimator: Estimator::Power,
                rho0: 0.6,
                start: 3.0,
                restart: true,
            },
            AgentEvent::EdgeDropped {
                peer: 5,
                estimator: Estimator::Soc,
            },
            AgentEvent::FunnelViolation {
                peer: 1,
                estimator: Estimator::Soc,
                xi: 1.2,
            },
            AgentEvent::Guard {
                peer: 1,
                estimator: Estimator::Power,
                action: GuardAction::MarginExchange,
            },
            AgentEvent::Guard {
                peer: 1,
                estimator: Estimator::Power,
                action: GuardAction::Retry,
            },
            AgentEvent::CertificateFailed {
                peer: 3,
                estimator: Estimator::Soc,
                certificate: 1.25,
            },
            AgentEvent::Guard {
                peer: 4,
                estimator: Estimator::Power,
                action: GuardAction::PredictionMissed,
            },
            AgentEvent::Guard {
                peer: 4,
                estimator: Estimator::Soc,
                action: GuardAction::Resync,
            },
            AgentEvent::Recertified {
                peer: 4,
                estimator: Estimator::Soc,
                after_ticks: 3,
            },
            AgentEvent::CertificateRecord {
                peer: 2,
                estimator: Estimator::Power,
                certificate: 0.875,
            },
            AgentEvent::LinkFault {
                peer: 4,
                estimator: Estimator::Soc,
                copies: 2,
                delay_ticks: 3,
            },
        ];
        for e in events {
            assert_eq!(
                AgentEventMsg::from_event(&e, Header::default()).to_event(),
                Ok(e)
            );
        }
    }

    #[test]
    fn an_unknown_event_code_is_an_error_not_a_retry() {
        let m = AgentEventMsg {
            kind: 12,
            ..Default::default()
        };
        assert_eq!(m.to_event(), Err(CodeError::new("AgentEventKind", 12)));
    }
}
