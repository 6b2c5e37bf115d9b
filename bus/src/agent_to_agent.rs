//! Agent → neighbours: the edge messages of the triggers, and their conversion from
//! and to the pure [`bess_agent::EdgeMessage`] (encode and decode side by side).

use crate::header::{has_header, HasHeader, Header};
use crate::CodeError;
use bess_agent::{Cause, EdgeMessage, Estimator, Payload};
use iceoryx2::prelude::*;

/// What an [`EdgeMsg`] carries (its `kind` byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum EdgeKind {
    /// Exchange protocol: "here is my value, send yours".
    Request = 0,
    /// Exchange protocol: the answer, with the replier's funnel.
    Reply = 1,
    /// A one-way sample (node broadcast, self trigger).
    Sample = 2,
    /// Certified protocol: the sender's predicted estimate (`value`) and its rate,
    /// applied by both ends at `sent_tick + D` (D = 1 without link delays).
    Update = 3,
    /// Certified protocol: the ends' models differ; both clear the edge.
    Reset = 4,
    /// Certified protocol on lossy links: update `exchange` was applied.
    Ack = 5,
}

crate::kind_codes!(EdgeKind: Request, Reply, Sample, Update, Reset, Ack);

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

/// Agent → neighbours: one edge message, only when a trigger fires.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::EdgeSample")]
pub struct EdgeMsg {
    pub header: Header,
    pub to: u32,
    /// [`estimator_code`].
    pub estimator: u8,
    /// An [`EdgeKind`].
    pub kind: u8,
    /// Why it was sent: [`cause_code`] (reporting only; 0 = not stated).
    pub cause: u8,
    #[serde(skip)]
    pub _reserved: u8,
    pub exchange: u32,
    #[serde(skip)]
    pub _reserved2: u32,
    pub sent_tick: u64,
    /// Reply: the tick both ends switch at. Certified update, ack and reset: the
    /// edge's epoch (the tick its current state began).
    pub apply_tick: u64,
    pub value: f64,
    pub rate: f64,
    /// Reply only: the replier's funnel before the pair (ρ0 NaN: none).
    pub funnel_rho0: f64,
    pub funnel_start: f64,
}

has_header!(EdgeMsg);

impl EdgeMsg {
    pub fn from_message(m: &EdgeMessage, header: Header) -> EdgeMsg {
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
    pub fn to_message(&self) -> Result<EdgeMessage, CodeError> {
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

#[cfg(test)]
mod tests {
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
