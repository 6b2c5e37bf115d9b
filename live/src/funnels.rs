//! The true ratio |x̂_a − x̂_b| / ρ_l(t) of every edge, live: what the run report
//! measures after the run (eq. 8 must keep it under 1), measured by the observer
//! over every tick while the run goes.
//!
//! Neither agent of an edge knows it (each holds only the other's last sent
//! estimate); it needs both ends' estimates of one tick and the edge's funnel.
//! [`FunnelWatch`] gathers, per tick, what the report's replay of the log uses:
//! the setpoints (with the estimates) the plant had in force ([`PlantTickMsg`]),
//! the link state of the measurements, and the agents' funnel events, and judges
//! each tick with the report's own [`EdgeFunnels`]. The channels arrive in
//! batches and in no common order, so a tick is judged only once the plant is
//! `lag_ticks` further on; a sample that still comes after its tick was judged is
//! counted as late (while none is, the totals equal the report's).

use bess_agent::{EdgeFunnels, Estimator};
use bess_agent_wire::AgentEventWire;
use bess_bus::{AgentEventMsg, InForce, MeasurementMsg, PlantTickMsg, SetpointMsg, AGE_SATURATED};
use bess_config::ValidScenario;
use serde::Serialize;
use std::collections::BTreeMap;

/// Per edge (`"a-b"`, battery ids), `[power, SoC]` ratios.
pub type EdgeRatios = BTreeMap<String, [Option<f64>; 2]>;

/// What the watch judged since its previous sample (published as JSON on
/// `bess/live_funnels`, twenty times a second).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FunnelSample {
    /// The last tick judged, and its simulated time (h).
    pub tick: u64,
    pub sim_time_h: f64,
    /// Ticks judged since the previous sample.
    pub ticks: u64,
    /// Per edge, the largest ratio over those ticks (`null`: not judged on any of
    /// them — the link was down, the edge dropped, or an end had no live agent).
    /// An infinite ratio (a non-finite estimate) is written as `f64::MAX`.
    pub ratio_max: EdgeRatios,
}

/// The watch's account since it started (in `bess/live_stats`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FunnelTotals {
    /// The first plant tick the watch saw. Above 0 (an observer attached to a
    /// running run) the funnel restarts before it were not seen: an edge restarted
    /// then is judged against its initial funnel until its next restart.
    pub first_tick: Option<u64>,
    /// Plant ticks judged.
    pub ticks_total: u64,
    /// Samples that came after their tick was judged (an agent event is then
    /// applied from the next tick on; a setpoint or link state is not used).
    pub late_total: u64,
    /// Per edge, the largest ratio of the whole watch (0: never judged, as the
    /// report writes it).
    pub ratio_max: BTreeMap<String, [f64; 2]>,
}

/// Gathers a run's samples per tick and judges every edge's funnel.
#[derive(Debug, Clone)]
pub struct FunnelWatch {
    funnels: EdgeFunnels,
    ids: Vec<u32>,
    step_h: f64,
    lag_ticks: u64,
    /// Per battery: its setpoints' `[P̂, Ê]` by the tick they were computed at.
    estimates: Vec<BTreeMap<u64, [f64; 2]>>,
    /// Per battery: the link mask of its measurement, by tick.
    masks: Vec<BTreeMap<u64, u64>>,
    /// Agent events not yet applied, by tick, in arrival order.
    events: BTreeMap<u64, Vec<(u32, bess_agent::AgentEvent)>>,
    /// Plant ticks not yet judged.
    plant_ticks: BTreeMap<u64, PlantTickMsg>,
    newest_plant_tick: Option<u64>,
    first_tick: Option<u64>,
    /// The last tick judged.
    judged: Option<u64>,
    window: Vec<[Option<f64>; 2]>,
    window_ticks: u64,
    totals: Vec<[f64; 2]>,
    ticks_total: u64,
    late_total: u64,
    keys: Vec<String>,
}

impl FunnelWatch {
    /// A watch of a run of `v` that judges a tick once the plant is `lag_ticks`
    /// ticks further on.
    pub fn new(v: &ValidScenario, lag_ticks: u64) -> FunnelWatch {
        let e = &v.scenario.estimator;
        let funnels = EdgeFunnels::new(&v.ids, v.graph.edges(), [e.power, e.soc]);
        let edges = funnels.edges().len();
        let keys = (0..edges)
            .filter_map(|l| funnels.ends(l))
            .map(|(a, b)| format!("{a}-{b}"))
            .collect();
        FunnelWatch {
            funnels,
            ids: v.ids.clone(),
            step_h: v.scenario.time.step,
            lag_ticks,
            estimates: vec![BTreeMap::new(); v.len()],
            masks: vec![BTreeMap::new(); v.len()],
            events: BTreeMap::new(),
            plant_ticks: BTreeMap::new(),
            newest_plant_tick: None,
            first_tick: None,
            judged: None,
            window: vec![[None; 2]; edges],
            window_ticks: 0,
            totals: vec![[0.0; 2]; edges],
            ticks_total: 0,
            late_total: 0,
            keys,
        }
    }

    fn index_of(&self, id: u32) -> Option<usize> {
        self.ids.iter().position(|&x| x == id)
    }

    /// Whether tick `k` has been judged already (counts the sample as late).
    fn late(&mut self, k: u64) -> bool {
        let late = self.judged.is_some_and(|j| k <= j);
        self.late_total += u64::from(late);
        late
    }

    /// Battery `battery`'s measurement (the plant sends it: the battery is the
    /// channel's, not the header's).
    pub fn note_measurement(&mut self, battery: u32, m: &MeasurementMsg) {
        let k = m.header.tick;
        if !self.late(k) {
            if let Some(i) = self.index_of(battery) {
                self.masks[i].insert(k, m.links_up);
            }
        }
    }

    /// A setpoint (the ready announcement carries no estimates and is skipped).
    pub fn note_setpoint(&mut self, s: &SetpointMsg) {
        if s.ready != 0 {
            return;
        }
        // A late setpoint is kept: a later tick with a saturated age may use it.
        self.late(s.header.tick);
        if let Some(i) = self.index_of(s.header.sender) {
            self.estimates[i].insert(s.header.tick, [s.power_estimate, s.soc_estimate]);
        }
    }

    /// An agent event; one that does not decode changes no funnel and is skipped.
    pub fn note_event(&mut self, e: &AgentEventMsg) {
        let Ok(event) = e.to_event() else {
            return;
        };
        if self.late(e.header.tick) {
            self.funnels.on_agent_event(e.header.sender, &event);
        } else {
            self.events
                .entry(e.header.tick)
                .or_default()
                .push((e.header.sender, event));
        }
    }

    pub fn note_plant_tick(&mut self, t: &PlantTickMsg) {
        let k = t.header.tick;
        if !self.late(k) {
            self.plant_ticks.insert(k, *t);
            self.newest_plant_tick = Some(self.newest_plant_tick.map_or(k, |n| n.max(k)));
            self.first_tick = Some(self.first_tick.map_or(k, |f| f.min(k)));
        }
    }

    /// Judges every plant tick the plant is `lag_ticks` past (with `flush`: every
    /// one noted), in tick order.
    pub fn judge(&mut self, flush: bool) {
        while let Some((&k, _)) = self.plant_ticks.first_key_value() {
            let ready = flush
                || self
                    .newest_plant_tick
                    .is_some_and(|n| n >= k.saturating_add(self.lag_ticks));
            if !ready {
                break;
            }
            if let Some(t) = self.plant_ticks.remove(&k) {
                self.judge_tick(&t);
            }
        }
    }

    fn judge_tick(&mut self, t: &PlantTickMsg) {
        let k = t.header.tick;
        // The tick's events first, as the report applies them.
        while let Some(entry) = self.events.first_entry() {
            if *entry.key() > k {
                break;
            }
            for (from, e) in entry.remove() {
                self.funnels.on_agent_event(from, &e);
            }
        }
        let in_force: Vec<Option<[f64; 2]>> = (0..self.ids.len())
            .map(|i| match t.in_force(i)? {
                InForce::At(tick) => self.estimates[i].get(&tick).copied(),
                InForce::AtOrBefore(tick) => self.estimates[i]
                    .range(..=tick)
                    .next_back()
                    .map(|(_, x)| *x),
            })
            .collect();
        // An edge is up as either end's measurement of this tick says.
        let links_up: Vec<bool> = self
            .funnels
            .edges()
            .iter()
            .map(|&(a, b)| {
                let says = |me: usize, peer: usize| {
                    self.masks[me]
                        .get(&k)
                        .map(|m| m & bess_config::graph::link_bit(self.ids[peer]) != 0)
                };
                says(a, b).or_else(|| says(b, a)).unwrap_or(false)
            })
            .collect();
        let (window, totals) = (&mut self.window, &mut self.totals);
        self.funnels.ratios(
            k as f64 * self.step_h,
            &in_force,
            &links_up,
            |l, estimator: Estimator, r| {
                let e = estimator.index();
                window[l][e] = Some(window[l][e].map_or(r, |m| m.max(r)));
                totals[l][e] = totals[l][e].max(r);
            },
        );
        self.window_ticks += 1;
        self.ticks_total += 1;
        self.judged = Some(k);
        // Forget what no later tick can use: link states up to k, setpoints older
        // than the oldest the plant can still have in force (the newest of those
        // stays, for a saturated age).
        for m in &mut self.masks {
            while m.first_key_value().is_some_and(|(&tick, _)| tick <= k) {
                m.pop_first();
            }
        }
        let horizon = (k + 1).saturating_sub(u64::from(AGE_SATURATED));
        for x in &mut self.estimates {
            while x.len() > 1 && x.keys().nth(1).is_some_and(|&second| second <= horizon) {
                x.pop_first();
            }
        }
    }

    /// What was judged since the previous call (`None`: no tick).
    pub fn take_sample(&mut self) -> Option<FunnelSample> {
        if self.window_ticks == 0 {
            return None;
        }
        let tick = self.judged.unwrap_or(0);
        let finite = |r: Option<f64>| r.map(|r| if r.is_finite() { r } else { f64::MAX });
        let ratio_max = self
            .keys
            .iter()
            .zip(&mut self.window)
            .map(|(key, w)| {
                let taken = std::mem::take(w);
                (key.clone(), [finite(taken[0]), finite(taken[1])])
            })
            .collect();
        let sample = FunnelSample {
            tick,
            sim_time_h: tick as f64 * self.step_h,
            ticks: self.window_ticks,
            ratio_max,
        };
        self.window_ticks = 0;
        Some(sample)
    }

    pub fn totals(&self) -> FunnelTotals {
        FunnelTotals {
            first_tick: self.first_tick,
            ticks_total: self.ticks_total,
            late_total: self.late_total,
            ratio_max: self
                .keys
                .iter()
                .cloned()
                .zip(self.totals.iter().copied())
                .collect(),
        }
    }
}

/// The JSON schema of [`FunnelSample`].
pub const FUNNEL_SAMPLE_SCHEMA: &str = r#"{
  "type": "object",
  "properties": {
    "tick": {"type": "integer"},
    "sim_time_h": {"type": "number"},
    "ticks": {"type": "integer"},
    "ratio_max": {"type": "object", "additionalProperties": {
      "type": "array", "items": {"type": ["number", "null"]}
    }}
  }
}"#;

#[cfg(test)]
mod tests {
    use super::*;
    use bess_agent::AgentEvent;
    use bess_bus::{Header, NO_SETPOINT};

    /// The built-in default scenario.
    fn scenario() -> ValidScenario {
        bess_config::from_str(
            include_str!("../../config/scenarios/default.toml"),
            "default.toml",
        )
        .expect("valid")
    }

    fn header(sender: u32, tick: u64) -> Header {
        Header {
            sender,
            tick,
            ..Header::default()
        }
    }

    fn setpoint(sender: u32, tick: u64, x: [f64; 2]) -> SetpointMsg {
        SetpointMsg {
            header: header(sender, tick),
            power_estimate: x[0],
            soc_estimate: x[1],
            ..SetpointMsg::default()
        }
    }

    fn measurement(tick: u64, links_up: u64) -> MeasurementMsg {
        MeasurementMsg {
            header: header(bess_bus::PLANT_ID, tick),
            links_up,
            ..MeasurementMsg::default()
        }
    }

    fn plant_tick(v: &ValidScenario, tick: u64, age: u8) -> PlantTickMsg {
        let mut t = PlantTickMsg {
            header: header(0, tick),
            ..PlantTickMsg::default()
        };
        for i in 0..v.len() {
            t.set_age(i, age);
        }
        t
    }

    /// Every battery's estimates at `tick`: `x(id)`, all links up.
    fn feed(w: &mut FunnelWatch, v: &ValidScenario, tick: u64, x: impl Fn(u32) -> [f64; 2]) {
        for &id in &v.ids {
            w.note_measurement(id, &measurement(tick, u64::MAX));
            w.note_setpoint(&setpoint(id, tick, x(id)));
        }
        w.note_plant_tick(&plant_tick(v, tick, 0));
    }

    #[test]
    fn a_tick_is_judged_with_both_ends_estimates_once_the_plant_is_past_the_lag() {
        let v = scenario();
        let mut w = FunnelWatch::new(&v, 2);
        let rho0 = v.scenario.estimator.soc.rho0;
        // Battery ids' SoC estimates 0.1·id apart at tick 0, equal afterwards.
        feed(&mut w, &v, 0, |id| [0.0, 0.1 * f64::from(id)]);
        feed(&mut w, &v, 1, |_| [0.0, 0.5]);
        w.judge(false);
        assert_eq!(
            w.take_sample(),
            None,
            "the plant is not 2 ticks past tick 0 yet"
        );
        feed(&mut w, &v, 2, |_| [0.0, 0.5]);
        w.judge(false);
        let s = w.take_sample().expect("tick 0 judged");
        assert_eq!((s.tick, s.ticks), (0, 1));
        for (key, r) in &s.ratio_max {
            let (a, b) = key.split_once('-').expect("a-b");
            let gap = 0.1 * (b.parse::<f64>().expect("id") - a.parse::<f64>().expect("id")).abs();
            let want = gap / rho0;
            assert!(
                (r[1].expect("judged") - want).abs() < 1e-12,
                "{key}: {r:?} vs {want}"
            );
            assert_eq!(r[0], Some(0.0), "{key}");
        }
        w.judge(true);
        let s = w.take_sample().expect("ticks 1 and 2");
        assert_eq!((s.tick, s.ticks), (2, 2));
        assert!(s.ratio_max.values().all(|r| r[1] == Some(0.0)));
        let t = w.totals();
        assert_eq!((t.first_tick, t.ticks_total, t.late_total), (Some(0), 3, 0));
        assert_eq!(t.ratio_max.len(), v.graph.edges().len());
    }

    #[test]
    fn a_funnel_restart_applies_from_its_tick_and_a_down_link_is_not_judged() {
        let v = scenario();
        let mut w = FunnelWatch::new(&v, 0);
        let (a, b) = {
            let &(ia, ib) = v.graph.edges().first().expect("an edge");
            (v.ids[ia], v.ids[ib])
        };
        let key = format!("{a}-{b}");
        let restart = AgentEventMsg::from_event(
            &AgentEvent::FunnelStarted {
                peer: b,
                estimator: Estimator::Soc,
                rho0: 100.0,
                start: v.scenario.time.step,
                restart: true,
            },
            header(a, 1),
        );
        let x = |id: u32| [0.0, if id == a { 1.0 } else { 0.0 }];
        // The event of tick 1 arrives before tick 0 is judged: tick 0 keeps ρ0.
        w.note_event(&restart);
        feed(&mut w, &v, 0, x);
        w.judge(false);
        let r0 = w.take_sample().expect("tick 0").ratio_max[&key][1].expect("judged");
        assert!((r0 - 1.0 / v.scenario.estimator.soc.rho0).abs() < 1e-12);
        feed(&mut w, &v, 1, x);
        w.judge(false);
        let r1 = w.take_sample().expect("tick 1").ratio_max[&key][1].expect("judged");
        assert!((r1 - 0.01).abs() < 1e-12, "restarted at ρ0 = 100: {r1}");
        // Tick 2: every link of `a` down in its measurement and in b's.
        for &id in &v.ids {
            let mask = if id == a || id == b { 0 } else { u64::MAX };
            w.note_measurement(id, &measurement(2, mask));
            w.note_setpoint(&setpoint(id, 2, x(id)));
        }
        w.note_plant_tick(&plant_tick(&v, 2, 0));
        w.judge(false);
        assert_eq!(
            w.take_sample().expect("tick 2").ratio_max[&key],
            [None, None]
        );
        // A sample of a judged tick is late, and counted.
        w.note_setpoint(&setpoint(a, 1, [0.0, 0.0]));
        assert_eq!(w.totals().late_total, 1);
    }

    #[test]
    fn the_estimates_in_force_follow_the_plant_ticks_ages() {
        let v = scenario();
        let mut w = FunnelWatch::new(&v, 0);
        let (a, b) = {
            let &(ia, ib) = v.graph.edges().first().expect("an edge");
            (v.ids[ia], v.ids[ib])
        };
        let key = format!("{a}-{b}");
        // Tick 0: a at 1.0, the others at 0. Tick 1: everyone at 0, but the plant
        // had a's setpoint of tick 0 in force (age 1), and nobody's for the rest.
        feed(&mut w, &v, 0, |id| [0.0, if id == a { 1.0 } else { 0.0 }]);
        w.judge(false);
        w.take_sample();
        for &id in &v.ids {
            w.note_measurement(id, &measurement(1, u64::MAX));
            w.note_setpoint(&setpoint(id, 1, [0.0, 0.0]));
        }
        let mut t = plant_tick(&v, 1, 0);
        t.set_age(v.index_of(a).expect("a"), 1);
        w.note_plant_tick(&t);
        w.judge(false);
        let s = w.take_sample().expect("tick 1");
        let rho = bess_agent::funnel::Funnel::with(
            &v.scenario.estimator.soc,
            v.scenario.estimator.soc.rho0,
            0.0,
        )
        .rho(v.scenario.time.step);
        assert!((s.ratio_max[&key][1].expect("judged") - 1.0 / rho).abs() < 1e-12);
        // No setpoint in force at one end: the edge is not judged.
        feed(&mut w, &v, 2, |_| [0.0, 0.0]);
        let mut t = plant_tick(&v, 3, 0);
        t.set_age(v.index_of(b).expect("b"), NO_SETPOINT);
        for &id in &v.ids {
            w.note_measurement(id, &measurement(3, u64::MAX));
            w.note_setpoint(&setpoint(id, 3, [0.0, 0.0]));
        }
        w.note_plant_tick(&t);
        w.judge(true);
        let s = w.take_sample().expect("ticks 2, 3");
        assert_eq!(s.ticks, 2);
        let schema: serde_json::Value = serde_json::from_str(FUNNEL_SAMPLE_SCHEMA).expect("JSON");
        let json = serde_json::to_value(&s).expect("serializes");
        for k in schema["properties"].as_object().expect("object").keys() {
            assert!(json.get(k).is_some(), "schema names {k}");
        }
    }
}
