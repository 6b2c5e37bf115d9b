//! Timing gates of `bess-hil run` and `bess-hil timing`: thresholds a run (or a
//! recorded log) must meet, so CI can gate on them; a miss is exit code 6. A gate
//! never passes on figures that were not measured: a lockstep run has no
//! deadlines (its lateness is written as 0), and a run may end without timing.

use bess_run::timing::TimingReport;

/// Timing thresholds a run (or a recorded log) must meet, so CI can gate on them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Gates {
    /// Largest allowed fraction of ticks whose wake-up was more than a period late.
    pub max_miss_rate: Option<f64>,
    /// Largest allowed p99 wake-up lateness, µs.
    pub max_p99_lateness_us: Option<f64>,
}

impl Gates {
    /// Refuses thresholds that cannot mean anything.
    pub fn check_values(&self) -> anyhow::Result<()> {
        if let Some(r) = self.max_miss_rate {
            if !(0.0..=1.0).contains(&r) {
                anyhow::bail!("--max-miss-rate {r}: a fraction of ticks, in [0, 1]");
            }
        }
        if let Some(us) = self.max_p99_lateness_us {
            if !(us.is_finite() && us >= 0.0) {
                anyhow::bail!("--max-p99-lateness-us {us}: must be a non-negative number of µs");
            }
        }
        Ok(())
    }

    /// Whether any threshold was asked for.
    pub fn any(&self) -> bool {
        self.max_miss_rate.is_some() || self.max_p99_lateness_us.is_some()
    }

    /// Refuses gates on a run in `mode` before it starts: only a realtime run has
    /// deadlines to be late for.
    pub fn check_mode(&self, mode: bess_run::Mode) -> anyhow::Result<()> {
        if self.any() && mode != bess_run::Mode::Realtime {
            anyhow::bail!(
                "--max-miss-rate and --max-p99-lateness-us judge deadlines, and a {mode} run has none (its plant ticks as fast as its agents answer): use --mode realtime"
            );
        }
        Ok(())
    }

    /// Every threshold the run's figures miss, as one error with exit code 6; also
    /// an error if the run reported no timing (`None`) or is not realtime.
    pub fn check(&self, t: Option<&TimingReport>) -> anyhow::Result<()> {
        if !self.any() {
            return Ok(());
        }
        let Some(t) = t else {
            return Err(not_measured("the run reported no timing figures".into()));
        };
        self.measured(&t.mode)?;
        self.check_figures(t.deadline_misses, t.ticks, t.lateness_p99_us)
    }

    /// The same on a recorded run's schedulability report.
    pub fn check_schedulability(
        &self,
        s: &bess_hil::report::schedulability::Schedulability,
    ) -> anyhow::Result<()> {
        if !self.any() {
            return Ok(());
        }
        self.measured(&s.mode)?;
        self.check_figures(s.overruns, s.ticks, s.lateness_us.p99)
    }

    fn measured(&self, mode: &str) -> anyhow::Result<()> {
        if mode == bess_run::Mode::Realtime.as_str() {
            Ok(())
        } else {
            Err(not_measured(format!(
                "a {mode} run has no deadlines: its lateness and misses are not measured"
            )))
        }
    }

    fn check_figures(&self, misses: u64, ticks: u64, p99_us: f64) -> anyhow::Result<()> {
        let mut missed = Vec::new();
        let rate = misses as f64 / ticks.max(1) as f64;
        if let Some(max) = self.max_miss_rate.filter(|&m| rate > m) {
            missed.push(format!(
                "deadline-miss rate {rate:.5} ({misses} of {ticks} ticks) > --max-miss-rate {max}"
            ));
        }
        if let Some(max) = self.max_p99_lateness_us.filter(|&m| p99_us > m) {
            missed.push(format!(
                "p99 lateness {p99_us:.1} µs > --max-p99-lateness-us {max}"
            ));
        }
        if missed.is_empty() {
            Ok(())
        } else {
            Err(bess_run::fail(
                bess_run::exit::TIMING,
                format!("timing gates missed: {}", missed.join("; ")),
            ))
        }
    }
}

/// A gate that could not be judged fails: exit code 6, saying why.
fn not_measured(why: String) -> anyhow::Error {
    bess_run::fail(
        bess_run::exit::TIMING,
        format!("timing gates not evaluated: {why}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gates_pass_and_fail_on_the_figures_with_exit_code_6() {
        // One overrun in ten ticks is a 0.1 miss rate.
        let r = TimingReport {
            mode: "realtime".into(),
            ticks: 10,
            deadline_misses: 1,
            lateness_p99_us: 3500.0,
            ..Default::default()
        };
        let pass = Gates {
            max_miss_rate: Some(0.1),
            max_p99_lateness_us: Some(4000.0),
        };
        assert!(pass.check(Some(&r)).is_ok());
        let fail = Gates {
            max_miss_rate: Some(0.05),
            max_p99_lateness_us: Some(100.0),
        };
        let e = fail.check(Some(&r)).expect_err("both gates missed");
        assert_eq!(bess_run::code_of(&e), bess_run::exit::TIMING);
        let text = e.to_string();
        assert!(
            text.contains("miss rate 0.10000") && text.contains("p99 lateness"),
            "{text}"
        );
        assert!(Gates {
            max_miss_rate: Some(1.5),
            max_p99_lateness_us: None
        }
        .check_values()
        .is_err());
    }

    #[test]
    fn a_gate_fails_on_figures_that_were_not_measured() {
        let gate = Gates {
            max_miss_rate: None,
            max_p99_lateness_us: Some(1.0),
        };
        // Lockstep writes lateness 0: it must not pass a 1 µs gate.
        let lockstep = TimingReport {
            mode: "lockstep".into(),
            ticks: 10,
            ..Default::default()
        };
        for e in [
            gate.check(Some(&lockstep)).expect_err("lockstep"),
            gate.check(None).expect_err("no timing"),
        ] {
            assert_eq!(bess_run::code_of(&e), bess_run::exit::TIMING);
            assert!(e.to_string().contains("not evaluated"), "{e}");
        }
        assert!(gate.check_mode(bess_run::Mode::Lockstep).is_err());
        assert!(gate.check_mode(bess_run::Mode::Realtime).is_ok());
        // No gate asked for: nothing to judge, nothing fails.
        let none = Gates::default();
        assert!(none.check(None).is_ok() && none.check(Some(&lockstep)).is_ok());
        assert!(none.check_mode(bess_run::Mode::Lockstep).is_ok());
    }
}
