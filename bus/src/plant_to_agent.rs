//! Plant → agent: the measurement of one tick.

use crate::header::{has_header, HasHeader, Header};
use iceoryx2::prelude::*;

/// The rule of [`MeasurementMsg::links_up`] (bit `p − 1` ⇔ neighbour `p`), kept
/// where the agent's driver decodes it.
pub use bess_config::graph::{all_links_up, link_bit};

crate::message! { "bess_hil::Measurement", "bess_hil/msg/Measurement",
    /// Plant → one agent, every tick: its measurement and the state of its links.
    pub struct MeasurementMsg {
        pub header: Header,
        pub soc: f64,
        pub load: f64,
        /// D_a, only for the node baseline's leader (else 0).
        pub average_load: f64,
        /// Bit `p − 1` set ⇔ the link to neighbour `p` carries traffic this tick
        /// ([`link_bit`]).
        pub links_up: u64,
        pub connected: u8,
        /// 1: the run is over; the agent answers nothing and exits.
        pub stop: u8,
        #[serde(skip)]
        pub _reserved: [u8; 6],
    }
}

has_header!(MeasurementMsg);
