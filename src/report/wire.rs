//! Messages on the wire, per directed edge and estimator: every copy that went on
//! the wire counted with its bytes and split by [`Cause`], and the inter-event
//! times of trigger decisions only (a retry, an answer, a start-up update or a
//! duplicate copy never shortens them). Fed in wire order by every runner alike,
//! so `sim` and the report of a recorded run agree.

use bess_agent::{Cause, EdgeMessage};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// Bytes one message occupies on the wire: the fixed shared-memory layout of
/// [`bess_bus::EdgeMsg`] (every kind uses the same sample size).
pub const BYTES_PER_MESSAGE: u64 = std::mem::size_of::<bess_bus::EdgeMsg>() as u64;

/// Upper ends, in seconds of simulated time, of the inter-event histogram's
/// buckets; the last bucket is open.
pub const INTER_EVENT_BUCKETS_S: [f64; 8] = [1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 300.0, 3600.0];

/// A delayed message goes on the wire after later ones: decisions are ordered in
/// a window of this many before their gaps are taken. A decision delayed past
/// this many later ones on its edge is not counted (jitter is a few ticks).
const REORDER_WINDOW: usize = 1024;

/// Messages on the wire by why they were sent.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct ByCause {
    /// The trigger rule fired (eq. 10, the certified own-error rule, a schedule).
    pub trigger: u64,
    /// The funnel guard forced it.
    pub guard: u64,
    /// Start-up and rejoin traffic.
    pub startup: u64,
    /// Replies and acknowledgements.
    pub answer: u64,
    pub retry: u64,
    /// Certified resets.
    pub resync: u64,
    /// The ideal trigger's free knowledge of the peer (a sample every tick).
    pub knowledge: u64,
    /// Not stated by the sender (an external agent, an older log).
    pub unstated: u64,
}

impl ByCause {
    fn slot(&mut self, c: Cause) -> &mut u64 {
        match c {
            Cause::Trigger => &mut self.trigger,
            Cause::Guard => &mut self.guard,
            Cause::Startup => &mut self.startup,
            Cause::Answer => &mut self.answer,
            Cause::Retry => &mut self.retry,
            Cause::Resync => &mut self.resync,
            Cause::Knowledge => &mut self.knowledge,
            Cause::Unstated => &mut self.unstated,
        }
    }
    /// Messages sent for cause `c`.
    pub fn get(&self, c: Cause) -> u64 {
        let mut copy = *self;
        *copy.slot(c)
    }
    fn add(&mut self, other: &ByCause) {
        for c in Cause::ALL {
            *self.slot(c) += other.get(c);
        }
    }
    /// `name count` for every cause with messages, in [`Cause::ALL`] order.
    pub fn nonzero(&self) -> Vec<(&'static str, u64)> {
        Cause::ALL
            .into_iter()
            .map(|c| (c.name(), self.get(c)))
            .filter(|&(_, n)| n > 0)
            .collect()
    }
}

/// One bucket of the inter-event histogram: gaps below `below_s` (and at or above
/// the previous bucket's); `None` is the open last bucket.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct InterEventBucket {
    pub below_s: Option<f64>,
    pub count: u64,
}

/// The wire on one directed edge for one estimator.
#[derive(Debug, Clone, Default)]
pub struct DirectedWire {
    /// Every copy that went on the wire.
    pub messages: u64,
    pub by_cause: ByCause,
    /// Distinct trigger decisions (by sent tick) that reached the wire.
    pub decisions: u64,
    /// Decision ticks not yet ordered, and the last one whose gap was taken.
    window: BTreeSet<u64>,
    last_taken: Option<u64>,
    pub min_gap_ticks: Option<u64>,
    pub histogram: [u64; INTER_EVENT_BUCKETS_S.len() + 1],
    dt_s: f64,
}

impl DirectedWire {
    /// `dt_h`: the scenario's step (hours per tick).
    pub fn new(dt_h: f64) -> DirectedWire {
        DirectedWire {
            dt_s: dt_h * 3600.0,
            ..Default::default()
        }
    }

    pub fn on_message(&mut self, m: &EdgeMessage) {
        self.messages += 1;
        *self.by_cause.slot(m.cause) += 1;
        let late = self.last_taken.is_some_and(|l| m.sent_tick <= l);
        if m.cause.is_decision() && !late && self.window.insert(m.sent_tick) {
            self.decisions += 1;
            if self.window.len() > REORDER_WINDOW {
                self.take_oldest();
            }
        }
    }

    fn take_oldest(&mut self) {
        let Some(tick) = self.window.pop_first() else {
            return;
        };
        if let Some(last) = self.last_taken {
            self.gap(tick - last);
        }
        self.last_taken = Some(tick);
    }

    fn gap(&mut self, ticks: u64) {
        self.min_gap_ticks = Some(self.min_gap_ticks.map_or(ticks, |g| g.min(ticks)));
        let s = ticks as f64 * self.dt_s;
        let bucket = INTER_EVENT_BUCKETS_S
            .iter()
            .position(|&b| s < b)
            .unwrap_or(INTER_EVENT_BUCKETS_S.len());
        self.histogram[bucket] += 1;
    }

    /// This edge with every decision's gap taken (the report's view).
    pub fn settled(&self) -> DirectedWire {
        let mut d = self.clone();
        while !d.window.is_empty() {
            d.take_oldest();
        }
        d
    }
}

/// The wire of one estimator over all its directed edges.
#[derive(Debug, Clone, Default)]
pub struct EstimatorWire {
    pub messages: u64,
    pub by_cause: ByCause,
    pub decisions: u64,
    pub min_gap_ticks: Option<u64>,
    pub histogram: Vec<InterEventBucket>,
}

impl EstimatorWire {
    /// Sums settled directed edges.
    pub fn of<'a>(edges: impl IntoIterator<Item = &'a DirectedWire>) -> EstimatorWire {
        let mut w = EstimatorWire::default();
        let mut hist = [0u64; INTER_EVENT_BUCKETS_S.len() + 1];
        for d in edges {
            w.messages += d.messages;
            w.by_cause.add(&d.by_cause);
            w.decisions += d.decisions;
            if let Some(g) = d.min_gap_ticks {
                w.min_gap_ticks = Some(w.min_gap_ticks.map_or(g, |m| m.min(g)));
            }
            for (h, x) in hist.iter_mut().zip(d.histogram) {
                *h += x;
            }
        }
        w.histogram = hist
            .iter()
            .enumerate()
            .map(|(i, &count)| InterEventBucket {
                below_s: INTER_EVENT_BUCKETS_S.get(i).copied(),
                count,
            })
            .collect();
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bess_agent::{Estimator, Payload};

    fn msg(sent_tick: u64, cause: Cause) -> EdgeMessage {
        EdgeMessage {
            from: 1,
            to: 2,
            estimator: Estimator::Power,
            seq: 0,
            sent_tick,
            payload: Payload::Sample { value: 0.0 },
            cause,
        }
    }

    #[test]
    fn gaps_are_of_decisions_only_and_survive_duplicates_and_reordering() {
        // dt = 0.36 s per tick.
        let mut d = DirectedWire::new(1e-4);
        for (tick, cause) in [
            (0, Cause::Startup),
            (3, Cause::Trigger),
            (3, Cause::Trigger), // a duplicate copy
            (4, Cause::Retry),   // not a decision: no 1-tick gap
            (12, Cause::Trigger),
            (9, Cause::Guard), // delayed: on the wire after 12
            (9, Cause::Answer),
        ] {
            d.on_message(&msg(tick, cause));
        }
        let d = d.settled();
        assert_eq!(d.messages, 7);
        assert_eq!(d.decisions, 3);
        assert_eq!(
            (d.by_cause.trigger, d.by_cause.guard, d.by_cause.retry),
            (3, 1, 1)
        );
        // Gaps 3→9 (6 ticks, 2.16 s) and 9→12 (3 ticks, 1.08 s).
        assert_eq!(d.min_gap_ticks, Some(3));
        assert_eq!(&d.histogram[..3], &[0, 1, 1]);
        let w = EstimatorWire::of([&d, &d]);
        assert_eq!((w.messages, w.decisions, w.min_gap_ticks), (14, 6, Some(3)));
        assert_eq!(w.histogram[1].count, 2);
        assert_eq!(w.histogram.last().map(|b| b.below_s), Some(None));
    }

    #[test]
    fn a_long_run_takes_every_gap_once() {
        let mut d = DirectedWire::new(1e-4);
        for k in 0..1000u64 {
            d.on_message(&msg(2 * k, Cause::Trigger));
        }
        let s = d.settled();
        assert_eq!(s.histogram.iter().sum::<u64>(), 999);
        assert_eq!(s.min_gap_ticks, Some(2));
    }
}
