//! Real-time controls of one process: CPU affinity, SCHED_FIFO, mlockall, timer
//! slack. Each is tried; what the OS refuses is said once and the process carries on.

use serde::{Deserialize, Serialize};

/// What to ask for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Controls {
    pub cpu: Option<usize>,
    pub fifo_priority: Option<i32>,
    pub mlockall: bool,
    pub timer_slack_ns: Option<u64>,
}

/// What was asked for and what is in force, as bit sets (1 affinity, 2 SCHED_FIFO,
/// 4 mlockall, 8 timer slack), so it fits a sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InForce {
    pub requested: u8,
    pub granted: u8,
}

pub const AFFINITY: u8 = 1;
pub const FIFO: u8 = 2;
pub const MLOCK: u8 = 4;
pub const SLACK: u8 = 8;

impl InForce {
    /// E.g. `"cpu, fifo, mlockall (refused: timer slack)"`; `"none"` if nothing asked.
    pub fn describe(&self) -> String {
        let names = |bits: u8| -> Vec<&str> {
            [
                (AFFINITY, "cpu"),
                (FIFO, "fifo"),
                (MLOCK, "mlockall"),
                (SLACK, "timer slack"),
            ]
            .iter()
            .filter(|(b, _)| bits & b != 0)
            .map(|(_, n)| *n)
            .collect()
        };
        if self.requested == 0 {
            return "none".into();
        }
        let refused = self.requested & !self.granted;
        let mut s = names(self.granted).join(", ");
        if s.is_empty() {
            s = "nothing".into();
        }
        if refused != 0 {
            s.push_str(&format!(" (refused: {})", names(refused).join(", ")));
        }
        s
    }
}

/// Command-line overrides of the scenario's `[realtime]` controls.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ControlArgs {
    /// Pin this process to CPU N.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Run under SCHED_FIFO at this priority (needs root or CAP_SYS_NICE).
    #[arg(long, value_name = "PRIO")]
    pub fifo: Option<i32>,
    /// Lock all memory (mlockall).
    #[arg(long)]
    pub mlockall: bool,
    /// Timer slack in ns (SCHED_OTHER; the kernel default is 50 000).
    #[arg(long, value_name = "NS")]
    pub timer_slack_ns: Option<u64>,
}

impl ControlArgs {
    /// The scenario's controls with these flags on top.
    pub fn over(&self, base: Controls) -> Controls {
        Controls {
            cpu: self.cpu.or(base.cpu),
            fifo_priority: self.fifo.or(base.fifo_priority),
            mlockall: self.mlockall || base.mlockall,
            timer_slack_ns: self.timer_slack_ns.or(base.timer_slack_ns),
        }
    }
}

impl Controls {
    /// Applies the controls to the calling process; `who` names it in messages.
    pub fn apply(&self, who: &str) -> InForce {
        let mut f = InForce::default();
        let refuse = |what: &str, err: std::io::Error| {
            eprintln!("{who}: {what} refused by the OS ({err}); carrying on without it");
        };
        if let Some(cpu) = self.cpu {
            f.requested |= AFFINITY;
            let ok = super::sys::pin_to_cpu(cpu).is_ok();
            if ok {
                f.granted |= AFFINITY;
            } else {
                refuse(
                    &format!("pinning to CPU {cpu}"),
                    std::io::Error::last_os_error(),
                );
            }
        }
        if let Some(prio) = self.fifo_priority {
            f.requested |= FIFO;
            if super::sys::set_fifo(prio).is_ok() {
                f.granted |= FIFO;
            } else {
                refuse(
                    &format!("SCHED_FIFO priority {prio}"),
                    std::io::Error::last_os_error(),
                );
            }
        }
        if self.mlockall {
            f.requested |= MLOCK;
            if super::sys::lock_all_memory().is_ok() {
                f.granted |= MLOCK;
            } else {
                refuse("mlockall", std::io::Error::last_os_error());
            }
        }
        if let Some(ns) = self.timer_slack_ns {
            f.requested |= SLACK;
            if super::sys::set_timer_slack(ns).is_ok() {
                f.granted |= SLACK;
            } else {
                refuse("timer slack", std::io::Error::last_os_error());
            }
        }
        f
    }

    /// The plant's controls from the scenario's `[realtime]` section.
    pub fn plant(r: &bess_config::RealtimeConfig) -> Controls {
        Controls {
            cpu: r.plant_cpu,
            fifo_priority: r.fifo_priority,
            mlockall: r.mlockall,
            timer_slack_ns: r.timer_slack_ns,
        }
    }

    /// Agent number `index` (battery order): round robin over `agent_cpus`, one
    /// SCHED_FIFO priority below the plant.
    pub fn agent(r: &bess_config::RealtimeConfig, index: usize) -> Controls {
        Controls {
            cpu: (!r.agent_cpus.is_empty()).then(|| r.agent_cpus[index % r.agent_cpus.len()]),
            fifo_priority: r.fifo_priority.map(|p| p - 1),
            mlockall: r.mlockall,
            timer_slack_ns: r.timer_slack_ns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn describe_lists_granted_and_refused() {
        assert_eq!(InForce::default().describe(), "none");
        let f = InForce {
            requested: AFFINITY | FIFO | MLOCK,
            granted: AFFINITY | MLOCK,
        };
        assert_eq!(f.describe(), "cpu, mlockall (refused: fifo)");
    }

    #[test]
    fn agents_round_robin_one_priority_below_the_plant() {
        let r = bess_config::RealtimeConfig {
            agent_cpus: vec![0, 1],
            fifo_priority: Some(80),
            ..Default::default()
        };
        assert_eq!(Controls::agent(&r, 3).cpu, Some(1));
        assert_eq!(Controls::agent(&r, 3).fifo_priority, Some(79));
        assert_eq!(Controls::plant(&r).fifo_priority, Some(80));
    }

    #[test]
    fn timer_slack_is_granted_to_an_ordinary_process() {
        let f = Controls {
            timer_slack_ns: Some(1),
            ..Default::default()
        }
        .apply("test");
        assert_eq!(f.granted & SLACK, SLACK);
    }
}
