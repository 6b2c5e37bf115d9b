//! `bess-hil compare`: one scenario under every way its agents can communicate —
//! the continuous law, the ideal trigger (the yardstick), the certified protocol,
//! the exchange protocol and the node-broadcast stand-in of Case 2 — each played in
//! process by [`crate::sim`], and one row of figures per way, measured by the same
//! report.
//!
//! Only the `[trigger]` block changes between the variants (and, for the node
//! stand-in, the consensus gains). Where the scenario does not give a variant's
//! parameters they come from the built-in scenarios that define them: eq. (10)'s
//! thresholds (and, from a node scenario, the PPC gains) from `case1-event`, the
//! node stand-in's gains and thresholds from `case2-baseline`.

pub mod figure;

use crate::report::Report;
use anyhow::{Context, Result};
use bess_config::{Protocol, Scenario, TriggerConfig, TriggerMode, TriggerParams, ValidScenario};
use serde::{Deserialize, Serialize};

/// The ways to communicate, in table order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    Continuous,
    Ideal,
    Certified,
    Exchange,
    Node,
}

impl Variant {
    pub const ALL: [Variant; 5] = [
        Variant::Continuous,
        Variant::Ideal,
        Variant::Certified,
        Variant::Exchange,
        Variant::Node,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Variant::Continuous => "continuous",
            Variant::Ideal => "ideal",
            Variant::Certified => "certified",
            Variant::Exchange => "exchange",
            Variant::Node => "node",
        }
    }

    /// What the variant is, for the table's legend.
    pub fn legend(self) -> &'static str {
        match self {
            Variant::Continuous => "every estimate to every neighbour at every tick (mode = \"continuous\")",
            Variant::Ideal => "eq. (10) with the true h_ij(t): its events; knowing the peer is free (yardstick, not implementable intermittently; on lossless links)",
            Variant::Certified => "certified edge models (mode = \"event\", the default protocol)",
            Variant::Exchange => "eq. (10) against a model of the peer, request/reply (protocol = \"exchange\")",
            Variant::Node => "node-triggered broadcast, leader-fed power estimator (Case 2's Qian2023 stand-in)",
        }
    }
}

/// Eq. (10)'s thresholds and the node stand-in's parameters where the scenario
/// gives none, from the built-ins that define them.
struct Reference {
    event: [TriggerParams; 2],
    ppc_gains: [f64; 2],
    node: TriggerConfig,
    node_gains: [f64; 2],
}

fn reference() -> Result<Reference> {
    let (event, _) = crate::scenarios::load("case1-event")?;
    let (node, _) = crate::scenarios::load("case2-baseline")?;
    let t = &event.scenario.trigger;
    Ok(Reference {
        event: [threshold_only(&t.power), threshold_only(&t.soc)],
        ppc_gains: [
            event.scenario.estimator.power.k,
            event.scenario.estimator.soc.k,
        ],
        node: node.scenario.trigger.clone(),
        node_gains: [
            node.scenario.estimator.power.k,
            node.scenario.estimator.soc.k,
        ],
    })
}

fn threshold_only(p: &TriggerParams) -> TriggerParams {
    TriggerParams {
        c0: p.c0,
        c1: p.c1,
        alpha: p.alpha,
        ..Default::default()
    }
}

fn certified_only(p: &TriggerParams) -> TriggerParams {
    TriggerParams {
        sigma_inf: p.sigma_inf,
        sigma0: p.sigma0,
        sigma_decay: p.sigma_decay,
        prediction_bound: p.prediction_bound,
        ..Default::default()
    }
}

/// The scenario's thresholds if it has all three, else the reference's.
fn thresholds(own: &TriggerParams, reference: &TriggerParams) -> TriggerParams {
    if own.c0.is_some() && own.c1.is_some() && own.alpha.is_some() {
        threshold_only(own)
    } else {
        *reference
    }
}

fn trigger(mode: TriggerMode, protocol: Option<Protocol>, p: [TriggerParams; 2]) -> TriggerConfig {
    TriggerConfig {
        mode,
        period: None,
        peer_model: None,
        rule: None,
        xi_bar: None,
        leader: None,
        protocol,
        power: p[0],
        soc: p[1],
    }
}

/// `base` with the trigger (and, for the node stand-in, the gains) of `variant`.
fn variant_scenario(base: &Scenario, variant: Variant, r: &Reference) -> Scenario {
    let mut s = base.clone();
    let own = [&base.trigger.power, &base.trigger.soc];
    // A node scenario's c0/c1/α are its node trigger's, not eq. (10)'s.
    let event = if base.trigger.mode == TriggerMode::Node {
        r.event
    } else {
        [
            thresholds(own[0], &r.event[0]),
            thresholds(own[1], &r.event[1]),
        ]
    };
    if base.trigger.mode == TriggerMode::Node && variant != Variant::Node {
        // The node stand-in's k is a linear consensus gain, not the PPC's.
        s.estimator.power.k = r.ppc_gains[0];
        s.estimator.soc.k = r.ppc_gains[1];
    }
    s.trigger = match variant {
        Variant::Continuous => trigger(TriggerMode::Continuous, None, Default::default()),
        Variant::Ideal => trigger(TriggerMode::Event, Some(Protocol::Ideal), event),
        Variant::Exchange => trigger(TriggerMode::Event, Some(Protocol::Exchange), event),
        Variant::Certified => trigger(
            TriggerMode::Event,
            Some(Protocol::Certified),
            [certified_only(own[0]), certified_only(own[1])],
        ),
        Variant::Node => {
            if base.trigger.mode == TriggerMode::Node {
                base.trigger.clone()
            } else {
                s.estimator.power.k = r.node_gains[0];
                s.estimator.soc.k = r.node_gains[1];
                TriggerConfig {
                    leader: base.batteries.first().map(|b| b.id),
                    ..r.node.clone()
                }
            }
        }
    };
    if variant == Variant::Ideal {
        // Its knowledge of the peer is free: no lossy links for the yardstick.
        s.link_faults.clear();
    }
    s.name = format!("{} [{}]", base.name, variant.name());
    s
}

/// One variant's figures, power then SoC where a pair.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Row {
    pub variant: String,
    /// Every message on the wire (the ideal's include its free per-tick knowledge).
    pub messages_on_wire: [u64; 2],
    /// Trigger decisions (for the ideal: its events).
    pub events: [u64; 2],
    /// What the variant costs: messages on the wire, or for the ideal its events.
    pub cost: u64,
    pub min_inter_event_time_s: [Option<f64>; 2],
    pub funnel_ratio_max: [f64; 2],
    /// Certified only: the largest C on any edge.
    pub certificate_max: [Option<f64>; 2],
    /// Certified only: C < 1 and its premises held at every tick.
    pub certificate_held: Option<bool>,
    pub steady_error: [Option<f64>; 2],
    pub relative_imbalance_before_knee: f64,
    pub depletion_spread_h: Option<f64>,
}

/// The whole comparison.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Comparison {
    pub scenario: String,
    pub batteries: usize,
    pub ticks: u64,
    pub rows: Vec<Row>,
    /// Where a variant could not run (its scenario did not validate): why.
    pub skipped: Vec<(String, String)>,
}

fn pair<T>(r: &Report, f: impl Fn(&crate::report::EstimatorReport) -> T) -> [T; 2] {
    [f(&r.estimators[0]), f(&r.estimators[1])]
}

fn row(variant: Variant, r: &Report) -> Row {
    let events = pair(r, |e| e.events_total);
    let messages_on_wire = pair(r, |e| e.messages_on_wire);
    let certified = variant == Variant::Certified;
    Row {
        variant: variant.name().to_string(),
        messages_on_wire,
        events,
        cost: if variant == Variant::Ideal {
            events.iter().sum()
        } else {
            messages_on_wire.iter().sum()
        },
        min_inter_event_time_s: pair(r, |e| e.min_inter_event_time_s),
        funnel_ratio_max: pair(r, |e| e.funnel_ratio_max),
        certificate_max: pair(r, |e| {
            e.edges
                .iter()
                .filter_map(|x| x.certificate_max)
                .reduce(f64::max)
                .filter(|_| certified)
        }),
        certificate_held: certified.then(|| {
            r.estimators.iter().all(|e| {
                let g = &e.guard;
                g.certificate_failures + g.prediction_misses + g.resyncs == 0
            })
        }),
        steady_error: pair(r, |e| e.steady_error),
        relative_imbalance_before_knee: r.supply_demand.relative_imbalance_before_knee,
        depletion_spread_h: r.depletion.floor_time_spread_h,
    }
}

/// Plays `v` under every variant, two at a time (one per core);
/// `progress(ticks)` is called with ticks played since the last call.
pub fn compare(v: &ValidScenario, progress: &(dyn Fn(u64) + Sync)) -> Result<Comparison> {
    let r = reference().context("loading the reference thresholds")?;
    let base = &v.scenario;
    let mut runnable = Vec::new();
    let mut skipped = Vec::new();
    for variant in Variant::ALL {
        let s = variant_scenario(base, variant, &r);
        match bess_config::validate(s, &format!("{} under {}", base.name, variant.name())) {
            Ok(vs) => runnable.push((variant, vs)),
            Err(e) => skipped.push((variant.name().to_string(), e.to_string())),
        }
    }
    let mut reports: Vec<Option<Report>> = vec![None; runnable.len()];
    for (chunk, out) in runnable.chunks(2).zip(reports.chunks_mut(2)) {
        std::thread::scope(|scope| {
            for ((_, vs), slot) in chunk.iter().zip(out.iter_mut()) {
                scope.spawn(move || {
                    let mut last = 0;
                    *slot = Some(crate::sim::simulate(vs, |done, _| {
                        progress(done - last);
                        last = done;
                    }));
                });
            }
        });
    }
    let rows = runnable
        .iter()
        .zip(reports)
        .filter_map(|((variant, _), r)| r.map(|r| row(*variant, &r)))
        .collect();
    Ok(Comparison {
        scenario: base.name.clone(),
        batteries: v.len(),
        ticks: base.time.ticks(),
        rows,
        skipped,
    })
}

impl Comparison {
    pub fn row(&self, variant: Variant) -> Option<&Row> {
        self.rows.iter().find(|r| r.variant == variant.name())
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".into(), |x| format!("{x:.digits$}"))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2}×", a / b),
        _ => "—".into(),
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "compare {}: {} batteries, {} ticks; each cell power / SoC",
            self.scenario, self.batteries, self.ticks
        )?;
        let ideal = self.row(Variant::Ideal).map(|r| r.cost as f64);
        let cont = self.row(Variant::Continuous);
        writeln!(
            f,
            "{:<11} {:>19} {:>7} {:>17} {:>11} {:>13} {:>13} {:>13} {:>9} {:>8}",
            "variant",
            "on the wire",
            "×ideal",
            "events",
            "min gap s",
            "max |δ|/ρ",
            "max C",
            "steady ×cont",
            "imbal. %",
            "spread h"
        )?;
        for r in &self.rows {
            let steady = |k: usize| ratio(r.steady_error[k], cont.and_then(|c| c.steady_error[k]));
            writeln!(
                f,
                "{:<11} {:>19} {:>7} {:>17} {:>11} {:>13} {:>13} {:>13} {:>9} {:>8}",
                r.variant,
                format!("{} / {}", r.messages_on_wire[0], r.messages_on_wire[1]),
                ratio(Some(r.cost as f64), ideal),
                format!("{} / {}", r.events[0], r.events[1]),
                format!(
                    "{} / {}",
                    opt(r.min_inter_event_time_s[0], 1),
                    opt(r.min_inter_event_time_s[1], 1)
                ),
                format!(
                    "{:.3} / {:.3}",
                    r.funnel_ratio_max[0], r.funnel_ratio_max[1]
                ),
                format!(
                    "{} / {}",
                    opt(r.certificate_max[0], 3),
                    opt(r.certificate_max[1], 3)
                ),
                format!("{} / {}", steady(0), steady(1)),
                format!("{:.3}", 100.0 * r.relative_imbalance_before_knee),
                opt(r.depletion_spread_h, 3),
            )?;
        }
        writeln!(f)?;
        for v in Variant::ALL {
            writeln!(f, "  {:<11} {}", v.name(), v.legend())?;
        }
        writeln!(
            f,
            "  ×ideal: messages on the wire over the ideal trigger's events (the ideal's own: its events);\n  events: trigger decisions (retries, answers, start-up and duplicates apart), min gap between two on one directed edge;\n  max |δ|/ρ: true funnel ratio, both ends' estimates (≥ 1: funnel left); max C: the largest certificate on any edge;\n  steady ×cont: steady error over the continuous law's; imbal.: ∫|ΣP−ΣD| before the knee, % of demand; spread: depletion times"
        )?;
        for r in &self.rows {
            match r.certificate_held {
                Some(true) => writeln!(
                    f,
                    "  {}: certificate C < 1 and its premises held at every tick (funnel proven)",
                    r.variant
                )?,
                Some(false) => writeln!(
                    f,
                    "  {}: certificate NOT proven at every tick (see `bess-hil sim` of this variant)",
                    r.variant
                )?,
                None => {}
            }
        }
        for (variant, why) in &self.skipped {
            writeln!(f, "  {variant}: not run: {why}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_change_only_the_trigger_and_take_missing_thresholds_from_the_reference() {
        let r = reference().expect("built-ins load");
        let (v, _) = crate::scenarios::load("case1-certified").expect("built-in");
        let base = &v.scenario;
        for variant in Variant::ALL {
            let s = variant_scenario(base, variant, &r);
            assert_eq!(s.batteries, base.batteries);
            assert_eq!(s.graph, base.graph);
            assert_eq!(s.time, base.time);
            if variant != Variant::Node {
                assert_eq!(s.estimator, base.estimator);
            }
            bess_config::validate(s, variant.name()).expect("every variant validates");
        }
        let ideal = variant_scenario(base, Variant::Ideal, &r);
        assert_eq!(ideal.trigger.power.c0, Some(4.0), "case1-event's c0");
        let certified = variant_scenario(base, Variant::Certified, &r);
        assert_eq!(certified.trigger.power.sigma_inf, Some(0.03));
        let node = variant_scenario(base, Variant::Node, &r);
        assert_eq!(
            (node.trigger.leader, node.estimator.power.k),
            (Some(1), 20.0)
        );
    }
}
