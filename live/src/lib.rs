//! bess-live: what the live observer (`bess-live`, in `process/`) does with the
//! samples of a running bess-hil run, free of I/O.
//!
//! Data flow: the process drains every iceoryx2 service of the run as one more
//! read-only subscriber. Each sample goes through [`Forwarding::admit`] with the
//! samples of its sender that went missing before it (gaps in the sender's
//! sequence: the services overwrite the oldest sample when a reader falls behind,
//! so a slow observer loses samples, never slows a writer), and a [`Downsampler`]
//! keeps at most `rate_hz` samples a second per series (a channel and one sender;
//! for edge messages a directed edge and estimator), by the senders' own stamps,
//! so a 1 kHz, 64-agent run does not flood a browser. Channels that carry rare,
//! must-see samples (agent events, supervision, the recorder's status) are never
//! downsampled. What was received, forwarded, downsampled away and lost is
//! counted per channel ([`Tally`]); the plant's deadline misses and worst lateness
//! are counted over every tick ([`PlantWatch`]), not over the forwarded ones; both
//! are published once a second as [`LiveStats`]. [`FunnelWatch`] judges every
//! edge's true |x̂_a − x̂_b| / ρ over every tick, as the run report does after the
//! run, and publishes it per edge twenty times a second ([`FunnelSample`]).

#![forbid(unsafe_code)]

pub mod funnels;

pub use funnels::{FunnelSample, FunnelTotals, FunnelWatch, FUNNEL_SAMPLE_SCHEMA};

use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;

/// The live observer's default WebSocket address: this host only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Default forwarded rate per series, samples per second.
pub const DEFAULT_RATE_HZ: f64 = 50.0;

/// The dashboard's default address: the WebSocket's host, its port + 1 (port 0,
/// any free port, stays 0).
pub fn dashboard_addr(ws: SocketAddr) -> SocketAddr {
    let port = match ws.port() {
        0 => 0,
        p => p.saturating_add(1),
    };
    SocketAddr::new(ws.ip(), port)
}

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

    /// Whether the sample of `series` stamped `stamp_ns` (its sender's clock, so a
    /// backlog drained at once is thinned as it was sent) is kept.
    pub fn admit(&mut self, series: u64, stamp_ns: u64) -> bool {
        if self.min_interval_ns == 0 {
            return true;
        }
        let due = self.next_due_ns.entry(series).or_insert(0);
        if stamp_ns < *due {
            return false;
        }
        *due = stamp_ns.saturating_add(self.min_interval_ns);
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

/// What happens to one channel's samples: counted, then downsampled (unless the
/// channel is exempt).
#[derive(Debug, Clone)]
pub struct Forwarding {
    pub tally: Tally,
    downsampler: Option<Downsampler>,
}

impl Forwarding {
    /// `rate_hz`: `None` forwards every sample (rare, must-see channels).
    pub fn new(rate_hz: Option<f64>) -> Forwarding {
        Forwarding {
            tally: Tally::default(),
            downsampler: rate_hz.map(Downsampler::new),
        }
    }

    /// Counts a sample of `series` stamped `stamp_ns`, after `lost` samples of its
    /// sender that never reached the observer, and says whether to forward it.
    pub fn admit(&mut self, series: u64, stamp_ns: u64, lost: u64) -> bool {
        self.tally.received += 1;
        self.tally.lost += lost;
        let keep = self
            .downsampler
            .as_mut()
            .is_none_or(|d| d.admit(series, stamp_ns));
        if keep {
            self.tally.forwarded += 1;
        } else {
            self.tally.downsampled += 1;
        }
        keep
    }
}

/// The plant's deadlines, over every tick the observer received (the forwarded
/// plant ticks are a fiftieth of them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PlantWatch {
    /// Plant ticks received in the last interval.
    pub ticks: u64,
    /// Of those, ticks that overran their period (a missed deadline).
    pub missed: u64,
    /// The worst wake-up lateness among them, µs.
    pub lateness_max_us: f64,
    /// Since the observer started.
    pub ticks_total: u64,
    pub missed_total: u64,
}

impl PlantWatch {
    /// One plant tick: its lateness and how many periods it overran.
    pub fn note(&mut self, lateness_ns: u64, overrun_periods: u64) {
        self.ticks += 1;
        self.ticks_total += 1;
        if overrun_periods > 0 {
            self.missed += 1;
            self.missed_total += 1;
        }
        self.lateness_max_us = self.lateness_max_us.max(lateness_ns as f64 / 1e3);
    }
    /// The last interval's figures, and a fresh interval (the totals go on).
    pub fn take(&mut self) -> PlantWatch {
        let now = *self;
        (self.ticks, self.missed, self.lateness_max_us) = (0, 0, 0.0);
        now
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
    /// The plant's deadlines over that interval (every tick, not the forwarded).
    pub plant: PlantWatch,
    /// Length of that interval, seconds.
    pub interval_s: f64,
    /// The observer's own CPU time per wall second since it started (all its
    /// threads: the drain loop and the WebSocket server).
    pub cpu_utilisation: f64,
    /// Every edge's funnel ratio, judged over every tick since the start.
    pub funnels: FunnelTotals,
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
    "plant": {"type": "object", "properties": {
      "ticks": {"type": "integer"}, "missed": {"type": "integer"},
      "lateness_max_us": {"type": "number"},
      "ticks_total": {"type": "integer"}, "missed_total": {"type": "integer"}
    }},
    "interval_s": {"type": "number"},
    "cpu_utilisation": {"type": "number"},
    "funnels": {"type": "object", "properties": {
      "first_tick": {"type": ["integer", "null"]},
      "ticks_total": {"type": "integer"}, "late_total": {"type": "integer"},
      "ratio_max": {"type": "object", "additionalProperties": {
        "type": "array", "items": {"type": "number"}
      }}
    }}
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
    fn losses_and_downsampling_are_counted_apart() {
        let mut f = Forwarding::new(Some(1000.0));
        // Series 1 at 0, 2 and 4 ms (2 samples lost before the last), series 2 once.
        for (series, t, lost) in [
            (1, 0, 0),
            (1, 2_000_000, 0),
            (2, 2_000_000, 0),
            (1, 4_000_000, 2),
        ] {
            assert!(f.admit(series, t, lost));
        }
        // Within 1 ms of series 1's last kept sample: downsampled away; another
        // series is not.
        assert!(!f.admit(1, 4_500_000, 0));
        assert!(f.admit(7, 4_600_000, 0));
        assert!(!f.admit(1, 4_700_000, 0));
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
        assert!((0..10).all(|k| exempt.admit(1, 0, k % 2)));
        assert_eq!(exempt.tally.forwarded, 10);
        assert_eq!(exempt.tally.lost, 5);
    }

    #[test]
    fn a_backlog_drained_at_once_is_thinned_by_its_send_stamps() {
        // 250 samples sent 1 ms apart, all drained in one pass after a stall.
        let mut d = Downsampler::new(50.0);
        let kept = (0..250u64)
            .filter(|k| d.admit(1, 10_000_000 + k * 1_000_000))
            .count();
        assert_eq!(kept, 13, "one per 20 ms of send time");
        // A rate too small to hold in ns never overflows.
        let mut slow = Downsampler::new(1e-12);
        assert!(slow.admit(1, 5));
        assert!(!slow.admit(1, u64::MAX - 1));
    }

    #[test]
    fn the_plant_watch_counts_every_tick_per_interval_and_in_total() {
        let mut w = PlantWatch::default();
        for (late, overrun) in [(10_000, 0), (2_500_000, 2), (40_000, 0)] {
            w.note(late, overrun);
        }
        let first = w.take();
        assert_eq!(
            (first.ticks, first.missed, first.lateness_max_us),
            (3, 1, 2500.0)
        );
        w.note(5_000, 0);
        let second = w.take();
        assert_eq!(
            (second.ticks, second.missed, second.lateness_max_us),
            (1, 0, 5.0)
        );
        assert_eq!((second.ticks_total, second.missed_total), (4, 1));
    }

    #[test]
    fn the_dashboard_sits_one_port_above_the_websocket() {
        let at = |s: &str| s.parse::<SocketAddr>().expect("address");
        assert_eq!(dashboard_addr(at("127.0.0.1:8765")), at("127.0.0.1:8766"));
        assert_eq!(dashboard_addr(at("127.0.0.1:0")), at("127.0.0.1:0"));
        assert_eq!(dashboard_addr(at("[::1]:65535")), at("[::1]:65535"));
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
