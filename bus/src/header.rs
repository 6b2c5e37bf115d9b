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

/// Sender id of a bridge's own samples (a run across hosts: a host that went away).
pub const BRIDGE_ID: u32 = u32::MAX - 2;

/// Whether `sender` speaks for the agents' processes to the plant: the launcher
/// (a crash it saw), or a bridge (the agents' host went away).
pub fn is_supervisor(sender: u32) -> bool {
    sender == LAUNCHER_ID || sender == BRIDGE_ID
}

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

/// Samples a reader never saw: gaps in each sender's sequence numbers (the
/// recorder's and the live observer's loss accounting). A sender's first sample
/// counts none (a reader may start late), nor does a sequence that starts again
/// lower (a restarted process).
#[derive(Debug, Clone)]
pub struct SequenceGaps {
    /// Last sequence per sender: battery ids (and the plant, 0) index it directly.
    by_id: Vec<Option<u64>>,
    /// Other senders (the launcher's and the recorder's ids).
    other: std::collections::HashMap<u32, u64>,
}

impl Default for SequenceGaps {
    fn default() -> Self {
        SequenceGaps {
            by_id: vec![None; bess_config::MAX_BATTERIES + 1],
            other: std::collections::HashMap::new(),
        }
    }
}

impl SequenceGaps {
    /// A sample of `sender` with sequence `seq`: how many of its samples are missing
    /// just before it.
    pub fn note(&mut self, sender: u32, seq: u64) -> u64 {
        let last = match self.by_id.get_mut(sender as usize) {
            Some(slot) => slot.replace(seq),
            None => self.other.insert(sender, seq),
        };
        last.map_or(0, |last| seq.saturating_sub(last.saturating_add(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_per_sender_never_at_a_first_sample_or_a_restart() {
        let mut g = SequenceGaps::default();
        assert_eq!(g.note(1, 10), 0, "first sample of a sender");
        assert_eq!(g.note(1, 11), 0);
        assert_eq!(g.note(1, 14), 2);
        assert_eq!(g.note(2, 100), 0, "another sender starts late");
        assert_eq!(g.note(1, 1), 0, "a restarted sender");
        assert_eq!(g.note(RECORDER_ID, 5), 0);
        assert_eq!(g.note(RECORDER_ID, 9), 3, "ids beyond the batteries");
        assert_eq!(g.note(1, u64::MAX), u64::MAX - 2, "no overflow");
        assert_eq!(g.note(1, u64::MAX), 0);
    }
}
