//! Agent → neighbours: the edge messages of the triggers (their conversion from
//! and to the agent's own types is `bess-agent-wire`'s).

use crate::header::{has_header, HasHeader, Header};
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

crate::message! { "bess_hil::EdgeSample", "bess_hil/msg/EdgeSample",
    /// Agent → neighbours: one edge message, only when a trigger fires.
    pub struct EdgeMsg {
        pub header: Header,
        pub to: u32,
        /// The estimator: 0 power, 1 SoC.
        pub estimator: u8,
        /// An [`EdgeKind`].
        pub kind: u8,
        /// Why it was sent (reporting only; 0 = not stated).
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
}

has_header!(EdgeMsg);
