//! The triggers: which protocol carries edge events, the certified protocol's
//! parameters (σ(t), the prediction bounds, the apply delay D), and the rules on
//! `[trigger]`: eq. (10)'s event threshold, eq. (19)'s self trigger, the periodic
//! and node modes, and which fields each mode or protocol uses.

use super::topology::Topology;
use super::Problems;
use crate::load::LoadProfile;
use crate::schema::*;

/// The certified protocol's parameters of one estimator with defaults filled in
/// and the prediction bounds derived (`agent/src/certified.rs` uses them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CertifiedParams {
    pub sigma_inf: f64,
    pub sigma0: f64,
    /// Decay rate of σ(t), 1/time unit.
    pub sigma_decay: f64,
    /// b: bound on the one-tick prediction error |x(k+1) − x_pred(k+1)| with the
    /// linear prediction, the largest over all batteries (both ends of an edge must
    /// use the same number).
    pub bound: f64,
    /// b_first: the same with a hold prediction, for a direction's first update
    /// (no previous sample of the signal yet).
    pub first_bound: f64,
    /// Updates are acknowledged (the scenario has lossy links): a sender that has no
    /// acknowledgement 2·D ticks after an update resets the edge.
    pub acknowledged: bool,
    /// D: both ends apply an update D ticks after it was sent, so a message up to
    /// D − 1 ticks late still keeps their models equal; 1 + the longest extra delay
    /// the scenario's link faults can add (1 without delays).
    pub apply_delay: u64,
}

impl CertifiedParams {
    /// D, at least 1.
    pub fn delay(&self) -> u64 {
        self.apply_delay.max(1)
    }
    /// σ(s) = σ∞ + (σ0 − σ∞)·e^{−decay·s}, s = time since the edge's funnel start.
    pub fn sigma(&self, s: f64) -> f64 {
        self.sigma_inf + (self.sigma0 - self.sigma_inf) * (-self.sigma_decay * s.max(0.0)).exp()
    }
}

/// Rounding allowance added to the derived prediction bounds: the agent's
/// prediction `x + ((x − x_prev)/dt)·dt` differs from `2x − x_prev` by a few ulps.
pub const PREDICTION_ROUNDING: f64 = 1e-12;

/// Default σ∞ of the certified protocol: power, SoC.
pub const SIGMA_INF: [f64; 2] = [0.03, 0.01];
/// Default σ0 of the certified protocol.
pub const SIGMA0: f64 = 0.4;

impl Scenario {
    /// How edge events are carried: the protocol of `mode = "event"` (default
    /// certified); `None` in every other mode.
    pub fn protocol(&self) -> Option<Protocol> {
        (self.trigger.mode == TriggerMode::Event).then(|| self.trigger.protocol.unwrap_or_default())
    }
    /// Whether edge events use the certified protocol.
    pub fn certified(&self) -> bool {
        self.protocol() == Some(Protocol::Certified)
    }
}

/// The certified protocol's D: 1 + the longest extra delay a message can get. The
/// transport adds the delays of every fault on a link, so per graph edge this sums
/// fixed delay plus jitter over the faults that name it or every link (their time
/// windows ignored: they may overlap), and takes the largest edge.
pub fn certified_apply_delay(s: &Scenario) -> u64 {
    let on = |f: &LinkFault, [a, b]: [u32; 2]| {
        f.link
            .is_none_or(|[x, y]| (x == a && y == b) || (x == b && y == a))
    };
    s.graph
        .edges
        .iter()
        .map(|&e| {
            s.link_faults
                .iter()
                .filter(|f| on(f, e))
                .map(|f| f.delay_ticks.saturating_add(f.jitter_ticks))
                .fold(0u64, u64::saturating_add)
        })
        .max()
        .unwrap_or(0)
        .saturating_add(1)
}

/// The certified parameters with defaults and derived bounds, or `None` if the
/// scenario does not use the certified protocol. Power: b = dt²·sup|D̈_i| and
/// b_first = dt·sup|D′_i| over every battery; SoC: 0, since the agent predicts its
/// SoC with the plant's own eq. (1) step ([`crate::soc_step`]).
pub fn certified_params(s: &Scenario) -> Option<[CertifiedParams; 2]> {
    if !s.certified() {
        return None;
    }
    let dt = s.time.step;
    let loads: Vec<LoadProfile> = s
        .batteries
        .iter()
        .map(|b| LoadProfile::new(&b.load))
        .collect();
    let accel = loads.iter().map(LoadProfile::sup_accel).fold(0.0, f64::max);
    let rate = loads.iter().map(LoadProfile::sup_rate).fold(0.0, f64::max);
    let derived = [
        (
            dt * dt * accel + PREDICTION_ROUNDING,
            dt * rate + PREDICTION_ROUNDING,
        ),
        (0.0, 0.0),
    ];
    let mut out = [CertifiedParams {
        sigma_inf: 0.0,
        sigma0: 0.0,
        sigma_decay: 0.0,
        bound: 0.0,
        first_bound: 0.0,
        acknowledged: false,
        apply_delay: 1,
    }; 2];
    for (e, (tp, p)) in [
        (&s.trigger.power, &s.estimator.power),
        (&s.trigger.soc, &s.estimator.soc),
    ]
    .into_iter()
    .enumerate()
    {
        let bound = tp.prediction_bound.unwrap_or(derived[e].0);
        out[e] = CertifiedParams {
            sigma_inf: tp.sigma_inf.unwrap_or(SIGMA_INF[e]),
            sigma0: tp.sigma0.unwrap_or(SIGMA0),
            sigma_decay: tp.sigma_decay.unwrap_or(p.lambda),
            bound,
            first_bound: tp
                .prediction_bound
                .map_or(derived[e].1, |b| b.max(derived[e].1))
                .max(bound),
            acknowledged: !s.link_faults.is_empty(),
            apply_delay: certified_apply_delay(s),
        };
    }
    Some(out)
}

/// Every rule on `[trigger]`, in this order: the protocol's mode, each estimator's
/// trigger parameters (power, then SoC), the periodic interval, the peer model,
/// the ideal yardstick's preconditions, the self trigger's options, the leader.
pub(super) fn check_triggers(p: &mut Problems, s: &Scenario, topology: &Topology) {
    let t = &s.trigger;
    if t.protocol.is_some() && t.mode != TriggerMode::Event {
        p.add("trigger.protocol", "set", "only used by mode = \"event\"");
    }
    let resolved = certified_params(s);
    for (e, (name, tp, est)) in [
        ("power", &t.power, &s.estimator.power),
        ("soc", &t.soc, &s.estimator.soc),
    ]
    .into_iter()
    .enumerate()
    {
        match resolved.as_ref().map(|r| r[e]) {
            Some(c) => check_certified_estimator(p, name, tp, &c, est),
            None => check_threshold_estimator(p, name, tp, t.mode),
        }
    }
    check_period(p, t, s.time.step);
    check_peer_model(p, t, s.certified());
    check_ideal_yardstick(p, s);
    check_self_trigger_options(p, t);
    check_leader(p, t, topology);
}

/// Adds "only used by mode = …" for a field that is set in a mode that ignores it.
fn only_in_mode(p: &mut Problems, present: bool, field: &str, mode: &str) {
    if present {
        p.add(field, "set", format!("only used by mode = \"{mode}\""));
    }
}

/// One estimator's `trigger.<name>` under the certified protocol: σ∞, σ0, the
/// decay and the prediction bound b (which must leave a margin below σ∞·ρ∞/2);
/// eq. (10)'s threshold and `h_bar` are not used there.
fn check_certified_estimator(
    p: &mut Problems,
    name: &str,
    tp: &TriggerParams,
    c: &CertifiedParams,
    est: &EstimatorParams,
) {
    let f = |x: &str| format!("trigger.{name}.{x}");
    for (field, v) in [("c0", tp.c0), ("c1", tp.c1), ("alpha", tp.alpha)] {
        if let Some(v) = v {
            p.add(
                f(field),
                v,
                "not used by protocol = \"certified\" (its threshold is a share σ(t) of the funnel margin)",
            );
        }
    }
    p.check(
        c.sigma_inf.is_finite() && c.sigma_inf > 0.0,
        &f("sigma_inf"),
        c.sigma_inf,
        "must be a finite number > 0",
    );
    p.check(
        c.sigma0.is_finite() && c.sigma0 >= c.sigma_inf && c.sigma0 < 0.5,
        &f("sigma0"),
        c.sigma0,
        "must lie in [sigma_inf, 0.5): both ends' bounds take 2σ of the margin",
    );
    p.finite_positive(&f("sigma_decay"), c.sigma_decay);
    p.check(
        c.bound.is_finite() && c.bound >= 0.0,
        &f("prediction_bound"),
        c.bound,
        "must be finite and ≥ 0",
    );
    let margin = c.sigma_inf * est.rho_inf;
    if c.bound.is_finite() && c.bound >= 0.5 * margin {
        p.add(
            f("prediction_bound"),
            format!("{:.3e}", c.bound),
            format!(
                "leaves no margin: b must stay below σ∞·ρ∞/2 = {:.3e} (σ∞ = {}, ρ∞ = {}), or every tick sends an update{}",
                0.5 * margin,
                c.sigma_inf,
                est.rho_inf,
                if tp.prediction_bound.is_none() {
                    " (b was derived from the load terms as dt²·sup|D̈|: use a smaller time.step or smoother loads)"
                } else {
                    ""
                }
            ),
        );
    }
    if tp.h_bar.is_some() {
        p.add(f("h_bar"), "set", "only used by mode = \"self\"");
    }
}

/// One estimator's `trigger.<name>` outside the certified protocol: no certified
/// fields, eq. (10)/(19)'s threshold `c0 + c1·e^{−α t}` where the mode needs it,
/// and `h_bar` exactly in the self mode (eq. 19).
fn check_threshold_estimator(p: &mut Problems, name: &str, tp: &TriggerParams, mode: TriggerMode) {
    let f = |x: &str| format!("trigger.{name}.{x}");
    let threshold = [("c0", tp.c0), ("c1", tp.c1), ("alpha", tp.alpha)];
    let certified_only = [
        ("sigma_inf", tp.sigma_inf),
        ("sigma0", tp.sigma0),
        ("sigma_decay", tp.sigma_decay),
        ("prediction_bound", tp.prediction_bound),
    ];
    for (field, v) in certified_only {
        if v.is_some() {
            p.add(f(field), "set", "only used by protocol = \"certified\"");
        }
    }
    // Eq. (10)/(19)'s threshold: needed by the exchange protocol, the self
    // trigger and the node baseline; the time-triggered modes do not use it.
    let uses_threshold = matches!(
        mode,
        TriggerMode::Event | TriggerMode::SelfTriggered | TriggerMode::Node
    );
    if uses_threshold {
        for (field, v) in threshold {
            if v.is_none() {
                p.add(
                    f(field),
                    "missing",
                    "needed by this trigger mode (eq. 10 / 19)",
                );
            }
        }
    }
    if let [(_, Some(c0)), (_, Some(c1)), (_, Some(alpha))] = threshold {
        p.check(
            c0.is_finite() && c0 >= 0.0,
            &f("c0"),
            c0,
            "must be finite and ≥ 0",
        );
        p.check(
            c1.is_finite() && c1 >= 0.0,
            &f("c1"),
            c1,
            "must be finite and ≥ 0",
        );
        p.finite_positive(&f("alpha"), alpha);
        if c0 <= 0.0 && uses_threshold {
            p.add(
                f("c0"),
                c0,
                "must be > 0: with c0 = 0 the threshold decays to 0 and the trigger approaches Zeno behaviour",
            );
        }
    }
    match (mode, tp.h_bar) {
        (TriggerMode::SelfTriggered, None) => p.add(
            f("h_bar"),
            "missing",
            "mode = \"self\" needs h_bar (eq. 19)",
        ),
        (TriggerMode::SelfTriggered, Some(h)) => p.finite_positive(&f("h_bar"), h),
        (_, Some(h)) => p.add(f("h_bar"), h, "only used by mode = \"self\""),
        _ => {}
    }
}

/// `trigger.period`: required by the periodic mode, a whole number (≥ 1) of
/// integration steps; unused elsewhere.
fn check_period(p: &mut Problems, t: &TriggerConfig, step: f64) {
    match t.mode {
        TriggerMode::Periodic => match t.period {
            None => p.add(
                "trigger.period",
                "missing",
                "mode = \"periodic\" needs period",
            ),
            Some(period) => {
                p.finite_positive("trigger.period", period);
                let ticks = period / step;
                if period < step {
                    p.add(
                        "trigger.period",
                        period,
                        format!("must be ≥ time.step = {step}"),
                    );
                } else if (ticks - ticks.round()).abs() > 1e-9 * ticks {
                    p.add(
                        "trigger.period",
                        period,
                        format!(
                            "must be a whole number of time.step = {step} (it is {ticks:.4} steps)"
                        ),
                    );
                }
            }
        },
        _ => only_in_mode(p, t.period.is_some(), "trigger.period", "periodic"),
    }
}

/// `trigger.peer_model`: only the event and self modes model the peer, and the
/// certified protocol needs no model (both ends hold the same ones).
fn check_peer_model(p: &mut Problems, t: &TriggerConfig, certified: bool) {
    if !matches!(t.mode, TriggerMode::Event | TriggerMode::SelfTriggered) {
        only_in_mode(
            p,
            t.peer_model.is_some(),
            "trigger.peer_model",
            "event\" or \"self",
        );
    } else if certified && t.peer_model.is_some() {
        p.add(
            "trigger.peer_model",
            "set",
            "not used by protocol = \"certified\" (both ends hold the same models)",
        );
    }
}

/// `protocol = "ideal"` knows the peer's estimate at every tick: it runs on
/// lossless links only and has no use for a peer model.
fn check_ideal_yardstick(p: &mut Problems, s: &Scenario) {
    if s.protocol() == Some(Protocol::Ideal) && !s.link_faults.is_empty() {
        p.add(
            "trigger.protocol",
            "\"ideal\"",
            "assumes the peer's estimate known at every tick, which [[link_fault]] takes away: the yardstick runs on lossless links only",
        );
    }
    if s.protocol() == Some(Protocol::Ideal) && s.trigger.peer_model.is_some() {
        p.add(
            "trigger.peer_model",
            "set",
            "not used by protocol = \"ideal\" (it knows the peer's estimate at every tick)",
        );
    }
}

/// The self trigger's `xi_bar` (in [0, 1)) and `rule`, unused in other modes.
fn check_self_trigger_options(p: &mut Problems, t: &TriggerConfig) {
    if t.mode == TriggerMode::SelfTriggered {
        if let Some(x) = t.xi_bar {
            p.check(
                (0.0..1.0).contains(&x),
                "trigger.xi_bar",
                x,
                "must lie in [0, 1)",
            );
        }
    } else {
        only_in_mode(p, t.rule.is_some(), "trigger.rule", "self");
        only_in_mode(p, t.xi_bar.is_some(), "trigger.xi_bar", "self");
    }
}

/// `trigger.leader`: the node baseline needs an existing battery; unused elsewhere.
fn check_leader(p: &mut Problems, t: &TriggerConfig, topology: &Topology) {
    match (t.mode, t.leader) {
        (TriggerMode::Node, None) => p.add(
            "trigger.leader",
            "missing",
            "mode = \"node\" needs the leader battery id",
        ),
        (TriggerMode::Node, Some(id)) if topology.index_of(id).is_none() => {
            p.add("trigger.leader", id, "battery does not exist")
        }
        (TriggerMode::Node, Some(_)) => {}
        (_, leader) => only_in_mode(p, leader.is_some(), "trigger.leader", "node"),
    }
}

#[cfg(test)]
mod tests {
    /// Link delays that add up past `u64::MAX` saturate: the scenario is judged
    /// (here: refused or accepted with its problems), validation never panics.
    #[test]
    fn link_delays_that_add_up_past_the_largest_tick_count_do_not_panic() {
        let base = include_str!("../../scenarios/fault-lossy-certified.toml");
        let huge = "[[link_fault]]\ndelay_ticks = 9223372036854775807\n";
        let text = format!("{base}\n{huge}{huge}");
        let judged = std::panic::catch_unwind(|| crate::from_str(&text, "huge.toml").is_ok());
        assert!(judged.is_ok(), "validation panicked");
    }
}
