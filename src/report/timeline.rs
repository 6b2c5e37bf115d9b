//! The report's timeline: what happened to the run's batteries and links, in tick
//! order. Every planned scenario event (`isolate`, `restore`, `link_down`,
//! `link_up`, `kill`, `restart`) and every supervision event (a crash the
//! supervisor saw, the rejoin of its new process, a battery given up), each with
//! the tick at which what it took out came back, so that a reader sees why a
//! claim was measured where it was.

use crate::report::SupervisionReport;
use bess_config::{EventAction, ValidScenario};
use serde::{Deserialize, Serialize};

/// One thing that happened, at a tick.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TimelineEntry {
    pub tick: u64,
    /// Simulated time of the tick, in the scenario's time unit (hours).
    pub time_h: f64,
    /// `isolate`, `restore`, `link_down`, `link_up`, `kill`, `restart` (the
    /// scenario's), `crashed`, `rejoined`, `given_up` (the supervisor's).
    pub action: String,
    /// `scenario` (planned) or `supervisor` (unplanned).
    pub source: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<[u32; 2]>,
    /// The agent process it was about (crashes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<u32>,
    /// How the process ended (crashes): "signal 9", "exit code 3", …
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub how: Option<String>,
    /// For what takes a battery or link out: the tick it came back (`None`:
    /// not within the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejoin_tick: Option<u64>,
}

fn action_name(a: EventAction) -> &'static str {
    match a {
        EventAction::Isolate => "isolate",
        EventAction::Restore => "restore",
        EventAction::LinkDown => "link_down",
        EventAction::LinkUp => "link_up",
        EventAction::Kill => "kill",
        EventAction::Restart => "restart",
    }
}

/// The action that brings back what `action` took out.
fn comes_back_with(action: &str) -> Option<&'static str> {
    match action {
        "isolate" => Some("restore"),
        "link_down" => Some("link_up"),
        "kill" => Some("restart"),
        "crashed" => Some("rejoined"),
        _ => None,
    }
}

/// The scenario's planned events, in tick order.
pub fn planned(v: &ValidScenario) -> Vec<TimelineEntry> {
    let time = v.scenario.time;
    let mut entries: Vec<TimelineEntry> = v
        .scenario
        .events
        .iter()
        .map(|e| {
            let tick = time.tick_of(e.at);
            TimelineEntry {
                tick,
                time_h: time.time_of(tick),
                action: action_name(e.action).into(),
                source: "scenario".into(),
                battery: e.battery,
                link: e.link,
                pid: None,
                how: None,
                rejoin_tick: None,
            }
        })
        .collect();
    entries.sort_by_key(|e| e.tick);
    link_comebacks(&mut entries);
    entries
}

/// `entries` with the supervisor's crashes, rejoins and give-ups merged in.
pub fn with_supervision(
    mut entries: Vec<TimelineEntry>,
    sup: &SupervisionReport,
    v: &ValidScenario,
) -> Vec<TimelineEntry> {
    let time = v.scenario.time;
    let entry = |tick: u64, action: &str, battery: u32| TimelineEntry {
        tick,
        time_h: time.time_of(tick),
        action: action.into(),
        source: "supervisor".into(),
        battery: Some(battery),
        link: None,
        pid: None,
        how: None,
        rejoin_tick: None,
    };
    entries.retain(|e| e.source == "scenario");
    for c in &sup.crashes {
        entries.push(TimelineEntry {
            pid: Some(c.pid),
            how: Some(c.how.clone()),
            ..entry(c.tick, "crashed", c.battery)
        });
    }
    for &(battery, tick) in &sup.restarts {
        entries.push(entry(tick, "rejoined", battery));
    }
    for &battery in &sup.given_up {
        // Given up after its last crash.
        let tick = sup
            .crashes
            .iter()
            .filter(|c| c.battery == battery)
            .map(|c| c.tick)
            .max()
            .unwrap_or(0);
        entries.push(entry(tick, "given_up", battery));
    }
    // Stable: at one tick the scenario's entries first, then crash before rejoin.
    entries.sort_by_key(|e| e.tick);
    for e in &mut entries {
        e.rejoin_tick = None;
    }
    link_comebacks(&mut entries);
    entries
}

/// Sets each taking-out entry's `rejoin_tick` to the first later entry that
/// brings the same battery or link back.
fn link_comebacks(entries: &mut [TimelineEntry]) {
    for i in 0..entries.len() {
        let Some(back) = comes_back_with(&entries[i].action) else {
            continue;
        };
        let (battery, link, tick) = (entries[i].battery, entries[i].link, entries[i].tick);
        entries[i].rejoin_tick = entries[i + 1..]
            .iter()
            .find(|e| e.action == back && e.battery == battery && e.link == link && e.tick >= tick)
            .map(|e| e.tick);
    }
}

/// One line of the text report.
pub fn line(e: &TimelineEntry) -> String {
    let what = match (e.battery, e.link) {
        (Some(b), _) => format!("battery {b}"),
        (None, Some([a, b])) => format!("link {a}–{b}"),
        _ => String::new(),
    };
    let mut text = format!(
        "  tick {:>7} ({:.3} h)  {} {what}",
        e.tick, e.time_h, e.action
    );
    if let Some(pid) = e.pid {
        text += &format!(" (pid {pid})");
    }
    if let Some(how) = &e.how {
        text += &format!(": {how}");
    }
    text += if e.source == "scenario" {
        "  [planned]"
    } else {
        "  [supervisor]"
    };
    match (comes_back_with(&e.action), e.rejoin_tick) {
        (Some(_), Some(k)) => text += &format!("; back at tick {k}"),
        (Some(_), None) => text += "; not back within the run",
        _ => {}
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(events: &str) -> ValidScenario {
        let text = bess_hil_default().replacen("[[battery]]", &format!("{events}\n[[battery]]"), 1);
        bess_config::from_str_with_files(&text, "t", &|_| None).expect("valid")
    }

    fn bess_hil_default() -> String {
        crate::scenarios::builtin("default")
            .expect("default")
            .text
            .to_string()
    }

    #[test]
    fn planned_events_come_in_tick_order_with_their_comebacks() {
        let v = scenario(
            "[[event]]\nat = 1.0\naction = \"isolate\"\nbattery = 3\n\n[[event]]\nat = 1.5\naction = \"restore\"\nbattery = 3\n",
        );
        let t = planned(&v);
        let actions: Vec<&str> = t.iter().map(|e| e.action.as_str()).collect();
        assert_eq!(actions, ["isolate", "restore"]);
        assert_eq!(t[0].tick, v.scenario.time.tick_of(1.0));
        assert_eq!(t[0].rejoin_tick, Some(v.scenario.time.tick_of(1.5)));
        assert_eq!(t[1].rejoin_tick, None);
        assert!(line(&t[0]).contains("isolate battery 3"), "{}", line(&t[0]));
    }

    #[test]
    fn a_crash_is_linked_to_its_rejoin_and_a_give_up_has_none() {
        let v = scenario("");
        let sup = SupervisionReport {
            policy: "on-failure".into(),
            crashes: vec![
                crate::report::Crash {
                    battery: 2,
                    pid: 77,
                    tick: 100,
                    how: "signal 9".into(),
                },
                crate::report::Crash {
                    battery: 4,
                    pid: 78,
                    tick: 300,
                    how: "exit code 3".into(),
                },
            ],
            restarts: vec![(2, 140)],
            ticks_without_agent: vec![0, 40, 0, 1000],
            given_up: vec![4],
        };
        let t = with_supervision(planned(&v), &sup, &v);
        let crash2 = t
            .iter()
            .find(|e| e.battery == Some(2) && e.action == "crashed");
        assert_eq!(crash2.and_then(|e| e.rejoin_tick), Some(140));
        let crash4 = t
            .iter()
            .find(|e| e.battery == Some(4) && e.action == "crashed");
        assert_eq!(crash4.map(|e| e.rejoin_tick), Some(None));
        assert!(t.iter().any(|e| e.action == "given_up" && e.tick == 300));
        assert!(t.windows(2).all(|w| w[0].tick <= w[1].tick));
    }
}
