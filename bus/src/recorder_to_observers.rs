//! Recorder → plant and observers: how far the log has got, and the recorder's lag.

use crate::header::{has_header, HasHeader, Header};
use iceoryx2::prelude::*;

crate::message! { "bess_hil::RecorderProgress", "bess_hil/msg/RecorderProgress",
    /// Recorder → plant, after each drain pass that took a new plant tick: the header's
    /// tick is the last plant tick written to the log. A lockstep plant waits on it so
    /// that a stalled recorder slows the run instead of losing samples. Not recorded.
    pub struct RecorderProgressMsg {
        pub header: Header,
    }
}

crate::message! { "bess_hil::RecorderStatus", "bess_hil/msg/RecorderStatus",
    /// Recorder → observers, every 100 ms: how far behind the recorder runs.
    pub struct RecorderStatusMsg {
        pub header: Header,
        /// Largest receive time − send stamp over the interval, ns.
        pub lag_max_ns: u64,
        /// Mean of the same, ns.
        pub lag_mean_ns: u64,
        /// Most samples taken in one drain pass over the interval (what had queued up).
        pub backlog_max: u64,
        /// Messages written so far.
        pub written: u64,
        /// Sequence gaps (lost samples) so far, all channels.
        pub lost: u64,
        /// Bytes of the current segment file at the last flush.
        pub file_bytes: u64,
        pub segment: u32,
        #[serde(skip)]
        pub _reserved: u32,
    }
}

has_header!(RecorderProgressMsg, RecorderStatusMsg);
