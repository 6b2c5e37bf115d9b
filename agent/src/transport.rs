//! Fault injection at the sending agent's transport layer (lossy links): for each
//! message, a deterministic draw from the scenario seed decides whether it is
//! dropped, delayed or duplicated. The same message always gets the same verdict,
//! so the in-process runner, a lockstep run and a replay inject identical faults.

use crate::message::EdgeMessage;
use bess_config::LinkFault;

/// What happens to one sent message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Verdict {
    /// How many copies arrive (0: dropped, 2: duplicated).
    pub copies: u8,
    /// Extra ticks before delivery (0: the next tick, as usual).
    pub delay_ticks: u64,
}

impl Verdict {
    pub const DELIVER: Verdict = Verdict {
        copies: 1,
        delay_ticks: 0,
    };
    pub fn is_fault(&self) -> bool {
        *self != Verdict::DELIVER
    }
}

/// The faults that apply to one sender, with the run's seed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Transport {
    pub seed: u64,
    pub faults: Vec<LinkFault>,
    /// Integration step, to map fault windows to ticks.
    pub dt: f64,
}

/// SplitMix64: a well-mixed 64-bit hash step.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform draw in [0, 1) keyed by the message and a salt.
fn uniform(seed: u64, m: &EdgeMessage, salt: u64) -> f64 {
    let key = [
        seed,
        m.from as u64,
        m.to as u64,
        m.estimator as u64,
        m.sent_tick,
        m.seq as u64,
        salt,
    ];
    let h = key.iter().fold(0u64, |acc, &x| mix(acc ^ x));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

impl Transport {
    pub fn is_lossless(&self) -> bool {
        self.faults.is_empty()
    }

    /// The verdict for message `m` (sent at `m.sent_tick`).
    pub fn verdict(&self, m: &EdgeMessage) -> Verdict {
        let t = m.sent_tick as f64 * self.dt;
        let mut v = Verdict::DELIVER;
        for (k, f) in self.faults.iter().enumerate() {
            let on_link = f
                .link
                .is_none_or(|[a, b]| (a == m.from && b == m.to) || (a == m.to && b == m.from));
            let active = f.from.is_none_or(|s| t >= s) && f.until.is_none_or(|e| t < e);
            if !on_link || !active {
                continue;
            }
            let salt = 4 * k as u64;
            if uniform(self.seed, m, salt) < f.drop {
                return Verdict {
                    copies: 0,
                    delay_ticks: 0,
                };
            }
            if uniform(self.seed, m, salt + 1) < f.duplicate {
                v.copies = 2;
            }
            let jitter = if f.jitter_ticks > 0 {
                (uniform(self.seed, m, salt + 2) * (f.jitter_ticks + 1) as f64) as u64
            } else {
                0
            };
            v.delay_ticks += f.delay_ticks + jitter.min(f.jitter_ticks);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{Estimator, Payload};

    fn msg(tick: u64, seq: u32) -> EdgeMessage {
        EdgeMessage {
            from: 1,
            to: 2,
            estimator: Estimator::Soc,
            seq,
            sent_tick: tick,
            payload: Payload::Sample { value: 0.0 },
            cause: crate::message::Cause::Trigger,
        }
    }

    fn lossy(drop: f64, duplicate: f64, jitter: u64) -> Transport {
        Transport {
            seed: 7,
            faults: vec![LinkFault {
                link: None,
                drop,
                duplicate,
                delay_ticks: 1,
                jitter_ticks: jitter,
                from: None,
                until: None,
            }],
            dt: 1e-4,
        }
    }

    #[test]
    fn verdicts_are_deterministic_and_match_the_rates() {
        let t = lossy(0.1, 0.05, 3);
        let n = 20_000;
        let verdicts: Vec<Verdict> = (0..n).map(|k| t.verdict(&msg(k, 0))).collect();
        assert_eq!(
            verdicts,
            (0..n).map(|k| t.verdict(&msg(k, 0))).collect::<Vec<_>>()
        );
        let dropped = verdicts.iter().filter(|v| v.copies == 0).count() as f64 / n as f64;
        let dup = verdicts.iter().filter(|v| v.copies == 2).count() as f64 / n as f64;
        assert!((dropped - 0.1).abs() < 0.01, "drop rate {dropped}");
        assert!((dup - 0.045).abs() < 0.01, "duplicate rate {dup}"); // 5 % of the 90 % kept
        let delays: Vec<u64> = verdicts
            .iter()
            .filter(|v| v.copies > 0)
            .map(|v| v.delay_ticks)
            .collect();
        assert!(delays.iter().all(|&d| (1..=4).contains(&d)));
        assert!((1..=4).all(|d| delays.contains(&d)), "jitter spans 0..=3");
    }

    #[test]
    fn faults_respect_link_and_window() {
        let mut t = lossy(1.0, 0.0, 0);
        t.faults[0].link = Some([2, 3]);
        assert_eq!(
            t.verdict(&msg(5, 0)),
            Verdict::DELIVER,
            "other link untouched"
        );
        t.faults[0].link = Some([2, 1]);
        assert_eq!(t.verdict(&msg(5, 0)).copies, 0, "either direction");
        t.faults[0].from = Some(1.0);
        assert_eq!(t.verdict(&msg(5, 0)), Verdict::DELIVER, "before the window");
        assert_eq!(t.verdict(&msg(20_000, 0)).copies, 0, "inside the window");
    }
}
