//! The [`Header`] every sample starts with, and the sender ids that are not batteries.

use iceoryx2::prelude::*;

/// Sender, sequence number, the tick and sim time it belongs to, and a
/// CLOCK_MONOTONIC send stamp (iceoryx2 headers carry no time).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Header")]
pub struct Header {
    /// Battery id, or [`PLANT_ID`] for the plant.
    pub sender: u32,
    #[serde(skip)]
    pub _reserved: u32,
    pub seq: u64,
    pub tick: u64,
    /// Simulated time of `tick` (hours).
    pub sim_time: f64,
    /// CLOCK_MONOTONIC at send, ns.
    pub send_stamp_ns: u64,
}

/// Sender id of the plant.
pub const PLANT_ID: u32 = 0;

/// Sender id of the launcher's samples.
pub const LAUNCHER_ID: u32 = u32::MAX - 1;

/// Sender id of the recorder's own samples.
pub const RECORDER_ID: u32 = u32::MAX;

/// Every message type carries a [`Header`] first.
pub trait HasHeader {
    fn header(&self) -> Header;
}

macro_rules! has_header {
    ($($t:ty),*) => { $(impl HasHeader for $t { fn header(&self) -> Header { self.header } })* };
}
pub(crate) use has_header;
