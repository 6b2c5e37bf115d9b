//! bess-agent-wire: the agent's own types on the bus. The pure algorithm
//! (`bess-agent`: estimators, triggers, allocation) knows nothing of shared
//! memory, and the bus (`bess-bus`: channels, layouts, services) nothing of the
//! algorithm; this crate converts between the two, both ways, side by side:
//! an [`EdgeMessage`] to and from an [`EdgeMsg`], an [`AgentEvent`] to and from an
//! [`AgentEventMsg`], a [`MeasurementMsg`] to the step's [`Measurement`], and the
//! codes of the agent's enums on the wire. It also holds the agent contract
//! ([`contract`]): the layouts and QoS an agent process must keep.
//!
//! The agent process encodes what its step sends and decodes what it receives;
//! `replay verify` decodes a log to feed every step its recorded inputs again;
//! the live view decodes events to follow funnels.

pub mod contract;

use bess_agent::{AgentEvent, Cause, EdgeMessage, Estimator, GuardAction, Measurement, Payload};
use bess_bus::{
    AgentEventKind, AgentEventMsg, CodeError, EdgeKind, EdgeMsg, Header, MeasurementMsg,
};

/// The wire code of a [`Cause`] (its `cause` byte). 0 is "not stated", which is
/// what a sender that leaves the byte zeroed means, and what a log written before
/// causes were recorded decodes to (the byte was CDR padding there, written 0).
pub fn cause_code(c: Cause) -> u8 {
    match c {
        Cause::Unstated => 0,
        Cause::Trigger => 1,
        Cause::Guard => 2,
        Cause::Startup => 3,
        Cause::Answer => 4,
        Cause::Retry => 5,
        Cause::Resync => 6,
        Cause::Knowledge => 7,
    }
}

/// The cause of a wire code; any other code is an error.
pub fn cause_of(code: u8) -> Result<Cause, CodeError> {
    Cause::ALL
        .into_iter()
        .find(|c| cause_code(*c) == code)
        .ok_or(CodeError::new("Cause", code))
}

/// The wire code of an estimator: its [`Estimator::index`] (0 power, 1 SoC).
pub fn estimator_code(e: Estimator) -> u8 {
    e.index() as u8
}

/// The estimator of a wire code; any other code is an error.
pub fn estimator_of(code: u8) -> Result<Estimator, CodeError> {
    Estimator::BOTH
        .into_iter()
        .find(|e| estimator_code(*e) == code)
        .ok_or(CodeError::new("Estimator", code))
}

/// An [`EdgeMsg`] from and to the agent's [`EdgeMessage`].
pub trait EdgeWire: Sized {
    fn from_message(m: &EdgeMessage, header: Header) -> Self;
    /// The pure message; an unknown kind or estimator code is an error.
    fn to_message(&self) -> Result<EdgeMessage, CodeError>;
}

impl EdgeWire for EdgeMsg {
    fn from_message(m: &EdgeMessage, header: Header) -> EdgeMsg {
        let (kind, value, rate, apply_tick) = match m.payload {
            Payload::Request { value, rate } => (EdgeKind::Request, value, rate, 0),
            Payload::Reply {
                value,
                rate,
                apply_tick,
                ..
            } => (EdgeKind::Reply, value, rate, apply_tick),
            Payload::Sample { value } => (EdgeKind::Sample, value, 0.0, 0),
            Payload::Update { value, rate, epoch } => (EdgeKind::Update, value, rate, epoch),
            Payload::Reset { .. } => (EdgeKind::Reset, 0.0, 0.0, m.sent_tick),
            Payload::Ack { epoch } => (EdgeKind::Ack, 0.0, 0.0, epoch),
        };
        EdgeMsg {
            header,
            to: m.to,
            estimator: estimator_code(m.estimator),
            kind: kind as u8,
            cause: cause_code(m.cause),
            exchange: m.seq,
            sent_tick: m.sent_tick,
            apply_tick,
            value,
            rate,
            funnel_rho0: match m.payload {
                Payload::Reply { funnel_rho0, .. } | Payload::Reset { funnel_rho0, .. } => {
                    funnel_rho0
                }
                _ => f64::NAN,
            },
            funnel_start: match m.payload {
                Payload::Reply { funnel_start, .. } | Payload::Reset { funnel_start, .. } => {
                    funnel_start
                }
                _ => 0.0,
            },
            ..Default::default()
        }
    }

    /// The pure message; an unknown kind or estimator code is an error.
    fn to_message(&self) -> Result<EdgeMessage, CodeError> {
        let payload = match EdgeKind::try_from(self.kind)? {
            EdgeKind::Request => Payload::Request {
                value: self.value,
                rate: self.rate,
            },
            EdgeKind::Reply => Payload::Reply {
                value: self.value,
                rate: self.rate,
                apply_tick: self.apply_tick,
                funnel_rho0: self.funnel_rho0,
                funnel_start: self.funnel_start,
            },
            EdgeKind::Sample => Payload::Sample { value: self.value },
            EdgeKind::Update => Payload::Update {
                value: self.value,
                rate: self.rate,
                epoch: self.apply_tick,
            },
            EdgeKind::Reset => Payload::Reset {
                funnel_rho0: self.funnel_rho0,
                funnel_start: self.funnel_start,
            },
            EdgeKind::Ack => Payload::Ack {
                epoch: self.apply_tick,
            },
        };
        Ok(EdgeMessage {
            from: self.header.sender,
            to: self.to,
            estimator: estimator_of(self.estimator)?,
            seq: self.exchange,
            sent_tick: self.sent_tick,
            payload,
            cause: cause_of(self.cause)?,
        })
    }
}

/// An [`AgentEventMsg`] from and to the agent's [`AgentEvent`].
pub trait AgentEventWire: Sized {
    fn from_event(e: &AgentEvent, header: Header) -> Self;
    /// The pure event; an unknown code is an error.
    fn to_event(&self) -> Result<AgentEvent, CodeError>;
}

impl AgentEventWire for AgentEventMsg {
    fn from_event(e: &AgentEvent, header: Header) -> AgentEventMsg {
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
    fn to_event(&self) -> Result<AgentEvent, CodeError> {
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

/// What the agent's step takes from a [`MeasurementMsg`].
pub trait MeasurementWire {
    fn measurement(&self) -> Measurement;
}

impl MeasurementWire for MeasurementMsg {
    /// What the agent's step takes from it.
    fn measurement(&self) -> Measurement {
        Measurement {
            soc: self.soc,
            load: self.load,
            connected: self.connected != 0,
            average_load: self.average_load,
        }
    }
}

#[cfg(test)]
mod edge_tests {
    use super::*;

    #[test]
    fn edge_messages_round_trip() {
        let cases = [
            Payload::Request {
                value: 0.25,
                rate: -1.5,
            },
            Payload::Reply {
                value: 0.125,
                rate: 2.0,
                apply_tick: 9,
                funnel_rho0: 0.6,
                funnel_start: 3.0,
            },
            Payload::Sample { value: -3.0 },
            Payload::Update {
                value: 0.5,
                rate: -0.25,
                epoch: 4,
            },
            Payload::Reset {
                funnel_rho0: 0.3,
                funnel_start: 1.5,
            },
            Payload::Ack { epoch: 4 },
        ];
        for (payload, cause) in cases
            .into_iter()
            .zip(Cause::ALL.into_iter().cycle().skip(1))
        {
            let m = EdgeMessage {
                from: 3,
                to: 4,
                estimator: Estimator::Soc,
                seq: 7,
                sent_tick: 8,
                payload,
                cause,
            };
            let h = Header {
                sender: 3,
                ..Default::default()
            };
            assert_eq!(EdgeMsg::from_message(&m, h).to_message(), Ok(m));
        }
    }

    #[test]
    fn unknown_kind_and_estimator_codes_are_rejected_not_defaulted() {
        let good = EdgeMsg {
            kind: EdgeKind::Sample as u8,
            ..Default::default()
        };
        assert!(good.to_message().is_ok());
        let bad_kind = EdgeMsg { kind: 6, ..good };
        assert_eq!(bad_kind.to_message(), Err(CodeError::new("EdgeKind", 6)));
        let bad_cause = EdgeMsg { cause: 8, ..good };
        assert_eq!(bad_cause.to_message(), Err(CodeError::new("Cause", 8)));
        let bad_estimator = EdgeMsg {
            estimator: 2,
            ..good
        };
        assert_eq!(
            bad_estimator.to_message(),
            Err(CodeError::new("Estimator", 2))
        );
    }
}

#[cfg(test)]
mod event_tests {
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
