//! The [`Header`] every sample starts with, and the sender ids that are not batteries.

use iceoryx2::prelude::*;

crate::message! { "bess_hil::Header", "bess_hil/Header",
    /// Sender, sequence number, the tick and sim time it belongs to, and a
    /// CLOCK_MONOTONIC send stamp (iceoryx2 headers carry no time).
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
}

/// Sender id of the plant.
pub const PLANT_ID: u32 = 0;

/// Sender id of the launcher's samples.
pub const LAUNCHER_ID: u32 = u32::MAX - 1;

/// Sender id of a bridge's own samples (a run across hosts: a host that went away).
pub const BRIDGE_ID: u32 = u32::MAX - 2;

/// Sender id of the launcher of host `host` (its index in the hosts file) of a
/// run across hosts, `bess-hil host`, where it watches that host's agents; the
/// plant's host's launcher is [`LAUNCHER_ID`]. Each launcher numbers its own
/// notices, so each has its own id.
pub fn host_launcher_id(host: usize) -> u32 {
    let last = MAX_HOSTS as u32 - 1;
    let host = u32::try_from(host).unwrap_or(last).min(last);
    LAUNCHER_ID - 2 - host
}

/// Hosts a hosts file may have: each gets its own [`host_launcher_id`].
pub use bess_config::MAX_HOSTS;

/// Whether `sender` is a launcher: the plant host's or another host's.
pub fn is_launcher(sender: u32) -> bool {
    sender == LAUNCHER_ID || (host_launcher_id(MAX_HOSTS - 1)..BRIDGE_ID).contains(&sender)
}

/// Whether `sender` speaks for the agents' processes to the plant: a launcher
/// (a crash it saw), or a bridge (the agents' host went away).
pub fn is_supervisor(sender: u32) -> bool {
    is_launcher(sender) || sender == BRIDGE_ID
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

    #[test]
    fn every_host_launcher_has_its_own_id_and_speaks_for_its_agents() {
        let ids: std::collections::BTreeSet<u32> = (0..MAX_HOSTS).map(host_launcher_id).collect();
        assert_eq!(ids.len(), MAX_HOSTS, "one id per host");
        for id in ids.iter().copied().chain([LAUNCHER_ID]) {
            assert!(is_launcher(id) && is_supervisor(id), "{id}");
            assert!(![PLANT_ID, BRIDGE_ID, RECORDER_ID].contains(&id));
        }
        assert!(!is_launcher(BRIDGE_ID) && is_supervisor(BRIDGE_ID));
        for other in [
            PLANT_ID,
            RECORDER_ID,
            1,
            64,
            host_launcher_id(MAX_HOSTS - 1) - 1,
        ] {
            assert!(!is_supervisor(other), "{other}");
        }
    }
}
