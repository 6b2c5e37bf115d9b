//! bess-live: what the live observer (`bess-live`, in `process/`) does with the
//! samples of a running bess-hil run, free of I/O.
//!
//! Data flow: the process drains every iceoryx2 service of the run as one more
//! read-only subscriber. Each sample goes through [`Forwarding::admit`]: its
//! sender's sequence number tells samples lost before the observer saw them (the
//! services overwrite the oldest sample when a reader falls behind, so a slow
//! observer loses samples, never slows a writer), and a [`Downsampler`] keeps at
//! most `rate_hz` samples a second per series (a channel and one sender), so a
//! 1 kHz, 64-agent run does not flood a browser. Channels that carry rare,
//! must-see samples (agent events, supervision, the recorder's status) are never
//! downsampled. What was received, forwarded, downsampled away and lost is
//! counted per channel ([`Tally`]) and published once a second as [`LiveStats`].

#![forbid(unsafe_code)]

use serde::Serialize;
use std::collections::{BTreeMap, HashMap};

/// The live observer's default WebSocket address: this host only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Default forwarded rate per series, samples per second.
pub const DEFAULT_RATE_HZ: f64 = 50.0;

/// At most one sample per series (a channel and a key within it: its sender, or
/// for edge messages the directed edge and estimator) per `1 / rate_hz` seconds (`rate_hz` ≤ 0 or
/// infinite: every sample).
#[derive(Debug, Clone)]
pub struct Downsampler {
    min_interval_ns: u64,
    /// Per series: the earliest time the next sample may be kept.
    next_due_ns: HashMap<u64, u64>,
}

impl Downsampler {
    pub fn new(rate_hz: f64) -> Downsampler {
        let min_interval_ns = if rate_hz.is_finite() && rate_hz > 0.0 {
            (1e9 / rate_hz) as u64
        } else {
            0
        };
        Downsampler {
            min_interval_ns,
            next_due_ns: HashMap::new(),
        }
    }

    /// Whether the sample of `series` arriving at `now_ns` is kept.
    pub fn admit(&mut self, series: u64, now_ns: u64) -> bool {
        if self.min_interval_ns == 0 {
            return true;
        }
        let due = self.next_due_ns.entry(series).or_insert(0);
        if now_ns < *due {
            return false;
        }
        *due = now_ns + self.min_interval_ns;
        true
    }
}

/// One channel's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    /// Samples the observer took off the service.
    pub received: u64,
    /// Samples it sent on to its clients.
    pub forwarded: u64,
    /// Samples it left out to keep to the rate.
    pub downsampled: u64,
    /// Samples it never saw: gaps in their senders' sequence numbers.
    pub lost: u64,
}

/// What happens to one channel's samples: loss accounting by sender sequence,
/// then downsampling (unless the channel is exempt).
#[derive(Debug, Clone)]
pub struct Forwarding {
    pub tally: Tally,
    last_seq: HashMap<u32, u64>,
    downsampler: Option<Downsampler>,
}

impl Forwarding {
    /// `rate_hz`: `None` forwards every sample (rare, must-see channels).
    pub fn new(rate_hz: Option<f64>) -> Forwarding {
        Forwarding {
            tally: Tally::default(),
            last_seq: HashMap::new(),
            downsampler: rate_hz.map(Downsampler::new),
        }
    }

    /// Counts a sample of `sender` with sequence `seq` in `series`, received at
    /// `now_ns`, and says whether to forward it. The first sample of a sender
    /// counts no loss (an observer may attach to a run that is already going).
    pub fn admit(&mut self, sender: u32, seq: u64, series: u64, now_ns: u64) -> bool {
        self.tally.received += 1;
        if let Some(last) = self.last_seq.insert(sender, seq) {
            self.tally.lost += seq.saturating_sub(last + 1);
        }
        let keep = self
            .downsampler
            .as_mut()
            .is_none_or(|d| d.admit(series, now_ns));
        if keep {
            self.tally.forwarded += 1;
        } else {
            self.tally.downsampled += 1;
        }
        keep
    }
}

/// Edge messages counted per directed edge (before downsampling), for a
/// messages-per-second view.
#[derive(Debug, Clone, Default)]
pub struct EdgeRates {
    counts: BTreeMap<(u32, u32), u64>,
}

impl EdgeRates {
    pub fn note(&mut self, from: u32, to: u32) {
        *self.counts.entry((from, to)).or_default() += 1;
    }
    /// The counts since the last call, as `"from->to"` keys, and a fresh start.
    pub fn take(&mut self) -> BTreeMap<String, u64> {
        std::mem::take(&mut self.counts)
            .into_iter()
            .map(|((f, t), n)| (format!("{f}->{t}"), n))
            .collect()
    }
}

/// The observer's own account, published as JSON once a second
/// (`bess/live_stats`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LiveStats {
    /// Seconds since the observer started.
    pub uptime_s: f64,
    /// Forwarded rate per series, samples per second (0: every sample).
    pub rate_hz: f64,
    /// Connected WebSocket clients.
    pub clients: usize,
    /// Per channel, since the observer started.
    pub channels: BTreeMap<String, Tally>,
    /// Edge messages per directed edge over the last interval.
    pub edge_messages: BTreeMap<String, u64>,
    /// Length of that interval, seconds.
    pub interval_s: f64,
    /// The observer's own CPU time per wall second since it started (all its
    /// threads: the drain loop and the WebSocket server).
    pub cpu_utilisation: f64,
}

impl LiveStats {
    /// Every channel's counters added up.
    pub fn total(&self) -> Tally {
        self.channels.values().fold(Tally::default(), |a, t| Tally {
            received: a.received + t.received,
            forwarded: a.forwarded + t.forwarded,
            downsampled: a.downsampled + t.downsampled,
            lost: a.lost + t.lost,
        })
    }
}

/// The JSON schema of [`LiveStats`] (Foxglove shows the channel with it).
pub const LIVE_STATS_SCHEMA: &str = r#"{
  "type": "object",
  "properties": {
    "uptime_s": {"type": "number"},
    "rate_hz": {"type": "number"},
    "clients": {"type": "integer"},
    "channels": {"type": "object", "additionalProperties": {
      "type": "object",
      "properties": {
        "received": {"type": "integer"}, "forwarded": {"type": "integer"},
        "downsampled": {"type": "integer"}, "lost": {"type": "integer"}
      }
    }},
    "edge_messages": {"type": "object", "additionalProperties": {"type": "integer"}},
    "interval_s": {"type": "number"},
    "cpu_utilisation": {"type": "number"}
  }
}"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_series_keeps_at_most_rate_samples_a_second() {
        let mut d = Downsampler::new(50.0);
        // 1 kHz for one second, two series interleaved.
        let kept: Vec<usize> = [1u64, 2]
            .iter()
            .map(|&s| (0..1000u64).filter(|k| d.admit(s, k * 1_000_000)).count())
            .collect();
        assert_eq!(kept, vec![50, 50]);
        // A series' first sample is always kept.
        assert!(d.admit(3, 5));
    }

    #[test]
    fn no_rate_keeps_everything() {
        for rate in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            let mut d = Downsampler::new(rate);
            assert!((0..100).all(|k| d.admit(1, k)), "{rate}");
        }
    }

    #[test]
    fn sequence_gaps_count_as_lost_per_sender_and_downsampling_separately() {
        let mut f = Forwarding::new(Some(1000.0));
        // Sender 1: 10, 11, 14 (2 lost); sender 2 attaches late at 100 (none lost).
        for (sender, seq, t) in [
            (1, 10, 0),
            (1, 11, 2_000_000),
            (2, 100, 2_000_000),
            (1, 14, 4_000_000),
        ] {
            assert!(f.admit(sender, seq, u64::from(sender), t));
        }
        // Within 1 ms of series 1's last kept sample: downsampled away; another
        // series of the same sender is not.
        assert!(!f.admit(1, 15, 1, 4_500_000));
        assert!(f.admit(1, 16, 7, 4_600_000));
        assert_eq!(f.tally.lost, 2);
        assert!(!f.admit(1, 17, 1, 4_700_000));
        assert_eq!(
            f.tally,
            Tally {
                received: 7,
                forwarded: 5,
                downsampled: 2,
                lost: 2
            }
        );
        let mut exempt = Forwarding::new(None);
        assert!((0..10).all(|k| exempt.admit(1, k, 1, 0)));
        assert_eq!(exempt.tally.forwarded, 10);
    }

    #[test]
    fn edge_rates_restart_after_take() {
        let mut r = EdgeRates::default();
        r.note(1, 2);
        r.note(1, 2);
        r.note(2, 1);
        let t = r.take();
        assert_eq!(t.get("1->2"), Some(&2));
        assert_eq!(t.get("2->1"), Some(&1));
        assert!(r.take().is_empty());
        let schema: serde_json::Value = serde_json::from_str(LIVE_STATS_SCHEMA).expect("JSON");
        let stats = serde_json::to_value(LiveStats::default()).expect("serializes");
        for key in schema["properties"].as_object().expect("object").keys() {
            assert!(
                stats.get(key).is_some(),
                "schema names {key}, stats lack it"
            );
        }
    }
}
