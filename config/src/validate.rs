//! Semantic validation: every rule a scenario must satisfy before anything runs.
//! All problems are collected (not just the first), each naming field, value and
//! reason. Pure: no I/O.

use crate::error::{ConfigError, Problem};
use crate::graph::Graph;
use crate::load::LoadProfile;
use crate::schema::*;

/// Largest battery count the runtime's fixed-size messages are laid out for.
pub const MAX_BATTERIES: usize = 64;

/// A scenario that passed validation, with the derived graph facts.
#[derive(Debug, Clone)]
pub struct ValidScenario {
    pub scenario: Scenario,
    /// Battery ids by index (file order); the graph uses these indices.
    pub ids: Vec<u32>,
    pub graph: Graph,
    /// `Diam(G)` of the full graph.
    pub diameter: usize,
    /// `λmax(L)` of the full graph.
    pub laplacian_max_eigenvalue: f64,
    /// `max_i (1/n)·Σ_j dist(i,j)` of the full graph.
    pub mean_distance_factor: f64,
    /// Largest stable integration step (see [`step_limit`]).
    pub step_limit: f64,
    /// The certified protocol's parameters per estimator (power, SoC), resolved;
    /// `None` unless `mode = "event"` with `protocol = "certified"`.
    pub certified: Option<[CertifiedParams; 2]>,
}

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

impl ValidScenario {
    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.ids.iter().position(|&x| x == id)
    }
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
    /// Paper's steady-state bound `Diam(G)·ρ∞/2` (eq. 11/18) for an estimator.
    pub fn paper_bound(&self, rho_inf: f64) -> f64 {
        self.diameter as f64 * rho_inf / 2.0
    }
}

/// Stability factor of the delayed sampled consensus `δ_{n+1} = δ_n − a·δ_{n−d}`:
/// stable iff `a < 2·sin(π/(2(2d+1)))` (2 without delay, 1 for d = 1, 0.618 for d = 2).
pub fn delay_factor(delay_ticks: u32) -> f64 {
    2.0 * (std::f64::consts::PI / (2.0 * (2.0 * delay_ticks as f64 + 1.0))).sin()
}

/// Ticks between taking an estimate and using the term built from it: a sample sent at
/// k is applied at k + 1 (time-triggered and node modes); an exchange requested at k is
/// answered at k + 1 and applied at k + 2 (event and self modes).
pub fn exchange_delay_ticks(scenario: &Scenario) -> u32 {
    if scenario.certified() {
        // A one-way update sent at k is applied at k + D.
        return certified_apply_delay(scenario)
            .try_into()
            .unwrap_or(u32::MAX);
    }
    match scenario.trigger.mode {
        TriggerMode::Event | TriggerMode::SelfTriggered => 2,
        TriggerMode::Continuous | TriggerMode::Periodic | TriggerMode::Node => 1,
    }
}

/// Largest integration step for which the sampled consensus dynamics stay stable at
/// consensus: the gain per step, `a = step·k·λmax(L)·J′(ξ)/ρ∞²` with J′(0) = 1 for the
/// PPC estimators (`a = step·k·λmax(L)` for the linear `node` baseline), must stay
/// below [`delay_factor`] of the mode's [`exchange_delay_ticks`]. Larger |ξ| shrinks
/// the limit further by J′(ξ); the agent's funnel guard handles that at run time.
/// The certified protocol's barrier acts on ρ̃ ≥ (1 − 2σ(t))·ρ(t), so its limit uses
/// the smallest such width over the horizon in place of ρ∞.
pub fn step_limit(scenario: &Scenario, lambda_max: f64) -> f64 {
    if lambda_max <= 0.0 {
        return f64::INFINITY;
    }
    let factor = delay_factor(exchange_delay_ticks(scenario));
    let certified = certified_params(scenario);
    let per = |p: &EstimatorParams, e: usize| match (scenario.trigger.mode, &certified) {
        (TriggerMode::Node, _) => factor / (p.k * lambda_max),
        (_, Some(c)) => {
            let w = narrowest_certified_width(p, &c[e], scenario.time.horizon);
            factor * w * w / (p.k * lambda_max)
        }
        _ => factor * p.rho_inf * p.rho_inf / (p.k * lambda_max),
    };
    per(&scenario.estimator.power, 0).min(per(&scenario.estimator.soc, 1))
}

/// min over [0, horizon] of (1 − 2σ(t))·ρ(t), on a grid of 2 000 points (both
/// factors are smooth exponentials; the grid minimum is within 0.1 % of the true one
/// for any decay the validation accepts), and never above ρ∞·(1 − 2σ∞).
fn narrowest_certified_width(p: &EstimatorParams, c: &CertifiedParams, horizon: f64) -> f64 {
    let width = |t: f64| {
        (1.0 - 2.0 * c.sigma(t)) * ((p.rho0 - p.rho_inf) * (-p.lambda * t).exp() + p.rho_inf)
    };
    let n = 2000;
    (0..=n)
        .map(|i| width(horizon * i as f64 / n as f64))
        .fold((1.0 - 2.0 * c.sigma_inf) * p.rho_inf, f64::min)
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
    1 + s
        .graph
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

struct Problems(Vec<Problem>);

impl Problems {
    fn add(&mut self, field: impl Into<String>, value: impl ToString, reason: impl Into<String>) {
        self.0.push(Problem {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        });
    }
    /// Adds a problem unless `ok`.
    fn check(&mut self, ok: bool, field: &str, value: f64, reason: &str) {
        if !ok {
            self.add(field, value, reason);
        }
    }
    fn finite_positive(&mut self, field: &str, value: f64) {
        self.check(
            value.is_finite() && value > 0.0,
            field,
            value,
            "must be a finite number > 0",
        );
    }
}

/// Validates a parsed scenario; `file` names it in errors.
pub fn validate(scenario: Scenario, file: &str) -> Result<ValidScenario, ConfigError> {
    let mut p = Problems(Vec::new());
    let s = &scenario;

    if s.name.trim().is_empty() {
        p.add("name", "\"\"", "must not be empty");
    }
    // Time base.
    p.finite_positive("time.horizon", s.time.horizon);
    p.finite_positive("time.step", s.time.step);
    p.finite_positive("time.tick_rate_hz", s.time.tick_rate_hz);
    if s.time.step > s.time.horizon {
        p.add("time.step", s.time.step, "must not exceed time.horizon");
    }
    if s.time.horizon.is_finite() && s.time.step > 0.0 && s.time.horizon / s.time.step > 1e9 {
        p.add(
            "time.step",
            s.time.step,
            "gives more than 1e9 ticks over the horizon",
        );
    }
    p.check(
        s.soc_floor > 0.0 && s.soc_floor < 1.0,
        "soc_floor",
        s.soc_floor,
        "a1 must lie in (0, 1)",
    );

    // Batteries.
    if s.batteries.is_empty() {
        p.add("battery", "[]", "at least one battery is required");
    }
    if s.batteries.len() > MAX_BATTERIES {
        p.add(
            "battery",
            s.batteries.len(),
            format!("at most {MAX_BATTERIES} batteries are supported"),
        );
    }
    let mut ids: Vec<u32> = Vec::new();
    for (i, b) in s.batteries.iter().enumerate() {
        let f = |x: &str| format!("battery[{i}].{x}");
        if b.id == 0 || b.id as usize > MAX_BATTERIES {
            p.add(f("id"), b.id, format!("must be in 1..={MAX_BATTERIES}"));
        }
        if ids.contains(&b.id) {
            p.add(f("id"), b.id, "duplicate battery id");
        }
        ids.push(b.id);
        p.check(
            (0.0..=1.0).contains(&b.soc0),
            &f("soc0"),
            b.soc0,
            "SoC must lie in [0, 1]",
        );
        p.finite_positive(&f("time_scale"), b.time_scale);
        if let Some(c) = b.capacity_kwh {
            p.finite_positive(&f("capacity_kwh"), c);
        }
        if let Some(a) = b.agent.as_ref().filter(|a| a.program.trim().is_empty()) {
            p.add(
                f("agent.program"),
                format!("{:?}", a.program),
                "must name a program",
            );
        }
        for (ti, term) in b.load.iter().enumerate() {
            let g = |x: &str| format!("battery[{i}].load[{ti}].{x}");
            let finite = |p: &mut Problems, name: &str, v: f64| {
                p.check(v.is_finite(), &g(name), v, "must be a finite number");
            };
            match term {
                LoadTerm::Constant { value } => finite(&mut p, "value", *value),
                LoadTerm::Sine {
                    amplitude,
                    period,
                    phase,
                } => {
                    finite(&mut p, "amplitude", *amplitude);
                    finite(&mut p, "phase", *phase);
                    p.finite_positive(&g("period"), *period);
                }
                LoadTerm::SmoothStep { height, at, width } => {
                    finite(&mut p, "height", *height);
                    finite(&mut p, "at", *at);
                    p.finite_positive(&g("width"), *width);
                }
                LoadTerm::Csv { file, points, .. } => {
                    if points.len() < 2 {
                        p.add(
                            g("file"),
                            format!("{file:?}"),
                            "series not loaded (needs ≥ 2 rows; load the scenario from a file)",
                        );
                    }
                }
            }
        }
    }
    let index_of = |id: u32| ids.iter().position(|&x| x == id);

    // Graph.
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for (e, &[a, b]) in s.graph.edges.iter().enumerate() {
        let field = format!("graph.edges[{e}]");
        let value = format!("[{a}, {b}]");
        match (index_of(a), index_of(b)) {
            (Some(ia), Some(ib)) => {
                if ia == ib {
                    p.add(
                        field,
                        value,
                        "self-loop: an edge needs two distinct batteries",
                    );
                } else if edges.contains(&(ia.min(ib), ia.max(ib))) {
                    p.add(field, value, "duplicate edge");
                } else {
                    edges.push((ia.min(ib), ia.max(ib)));
                }
            }
            (ia, _) => {
                let unknown = if ia.is_none() { a } else { b };
                p.add(field, value, format!("battery {unknown} does not exist"));
            }
        }
    }
    let graph = Graph::new(ids.len(), &edges);
    if !graph.is_connected() {
        let comps: Vec<Vec<u32>> = graph
            .components()
            .iter()
            .map(|c| c.iter().map(|&v| ids[v]).collect())
            .collect();
        p.add(
            "graph.edges",
            format!("{:?}", s.graph.edges),
            format!("the graph is disconnected; components {comps:?}"),
        );
    }

    // Estimators.
    for (name, e) in [("power", &s.estimator.power), ("soc", &s.estimator.soc)] {
        let f = |x: &str| format!("estimator.{name}.{x}");
        p.finite_positive(&f("k"), e.k);
        p.finite_positive(&f("k_r"), e.k_r);
        p.finite_positive(&f("rho0"), e.rho0);
        p.finite_positive(&f("rho_inf"), e.rho_inf);
        p.finite_positive(&f("lambda"), e.lambda);
        if e.rho0 <= e.rho_inf {
            p.add(
                f("rho0"),
                e.rho0,
                format!("must exceed rho_inf = {}", e.rho_inf),
            );
        }
        if e.k_r <= e.lambda {
            p.add(
                f("k_r"),
                e.k_r,
                format!("Theorem 1 needs k_r > lambda, but lambda = {}", e.lambda),
            );
        }
    }

    // Events: order, references, state transitions.
    let mut isolated = vec![false; ids.len()];
    let mut killed = vec![false; ids.len()];
    let mut link_down = vec![false; edges.len()];
    let mut last_at = 0.0;
    for (k, ev) in s.events.iter().enumerate() {
        let f = |x: &str| format!("event[{k}].{x}");
        if !(ev.at.is_finite() && ev.at >= 0.0 && ev.at < s.time.horizon) {
            p.add(
                f("at"),
                ev.at,
                format!(
                    "must lie in [0, horizon = {}) to take effect",
                    s.time.horizon
                ),
            );
        }
        if ev.at < last_at {
            p.add(
                f("at"),
                ev.at,
                format!("events must be in time order, but the previous one is at {last_at}"),
            );
        }
        last_at = last_at.max(ev.at);
        use EventAction::*;
        match ev.action {
            Isolate | Restore | Kill | Restart => {
                if ev.link.is_some() {
                    p.add(
                        f("link"),
                        format!("{:?}", ev.link),
                        "not used by this action; use `battery`",
                    );
                }
                let Some(id) = ev.battery else {
                    p.add(
                        f("battery"),
                        "missing",
                        format!("{:?} needs `battery`", ev.action),
                    );
                    continue;
                };
                let Some(i) = index_of(id) else {
                    p.add(f("battery"), id, "battery does not exist");
                    continue;
                };
                let (flag, want, verb) = match ev.action {
                    Isolate => (&mut isolated, false, "isolated"),
                    Restore => (&mut isolated, true, "not isolated"),
                    Kill => (&mut killed, false, "already killed"),
                    _ => (&mut killed, true, "not killed"),
                };
                if flag[i] != want {
                    let what = if matches!(ev.action, Isolate) {
                        "already isolated"
                    } else {
                        verb
                    };
                    p.add(
                        f("action"),
                        format!("{:?}", ev.action),
                        format!("battery {id} is {what} at that time"),
                    );
                }
                flag[i] = !want;
            }
            LinkDown | LinkUp => {
                if ev.battery.is_some() {
                    p.add(
                        f("battery"),
                        format!("{:?}", ev.battery),
                        "not used by this action; use `link`",
                    );
                }
                let Some([a, b]) = ev.link else {
                    p.add(
                        f("link"),
                        "missing",
                        format!("{:?} needs `link = [a, b]`", ev.action),
                    );
                    continue;
                };
                let pos = match (index_of(a), index_of(b)) {
                    (Some(ia), Some(ib)) => crate::graph::edge_between(&edges, ia, ib),
                    _ => None,
                };
                let Some(l) = pos else {
                    p.add(
                        f("link"),
                        format!("[{a}, {b}]"),
                        "not an edge of graph.edges",
                    );
                    continue;
                };
                let down = matches!(ev.action, LinkDown);
                if link_down[l] == down {
                    let state = if down { "already down" } else { "not down" };
                    p.add(
                        f("action"),
                        format!("{:?}", ev.action),
                        format!("link [{a}, {b}] is {state} at that time"),
                    );
                }
                link_down[l] = down;
            }
        }
    }

    // Initial disagreement vs ρ0, on edges active at t = 0 (events at t = 0 apply first).
    let mut down0 = vec![false; ids.len()];
    let mut link0 = vec![false; edges.len()];
    for ev in s.events.iter().filter(|e| e.at == 0.0) {
        if let Some(i) = ev.battery.and_then(index_of) {
            down0[i] = matches!(ev.action, EventAction::Isolate | EventAction::Kill);
        }
        if let Some([a, b]) = ev.link {
            if let (Some(ia), Some(ib)) = (index_of(a), index_of(b)) {
                if let Some(l) = crate::graph::edge_between(&edges, ia, ib) {
                    link0[l] = matches!(ev.action, EventAction::LinkDown);
                }
            }
        }
    }
    let loads_ready = s.batteries.iter().all(|b| {
        b.load
            .iter()
            .all(|t| !matches!(t, LoadTerm::Csv { points, .. } if points.len() < 2))
    });
    if s.batteries.len() == ids.len() && loads_ready {
        let loads: Vec<f64> = s
            .batteries
            .iter()
            .map(|b| LoadProfile::new(&b.load).value(0.0))
            .collect();
        for (l, &(a, b)) in edges.iter().enumerate() {
            if down0[a] || down0[b] || link0[l] {
                continue;
            }
            let checks = [
                (
                    "soc",
                    s.estimator.soc.rho0,
                    s.batteries[a].soc0,
                    s.batteries[b].soc0,
                    "E",
                ),
                ("power", s.estimator.power.rho0, loads[a], loads[b], "D"),
            ];
            for (name, rho0, xa, xb, sym) in checks {
                let delta = (xa - xb).abs();
                if rho0 <= delta {
                    p.add(
                        format!("estimator.{name}.rho0"),
                        rho0,
                        format!(
                            "must exceed the initial disagreement |{sym}_{}(0) − {sym}_{}(0)| = {delta:.6} on edge {}–{}",
                            ids[a], ids[b], ids[a], ids[b]
                        ),
                    );
                }
            }
        }
    }

    // Triggers.
    let t = &s.trigger;
    let certified = s.certified();
    if t.protocol.is_some() && t.mode != TriggerMode::Event {
        p.add("trigger.protocol", "set", "only used by mode = \"event\"");
    }
    let resolved = certified_params(s);
    for (e, (name, tp)) in [("power", &t.power), ("soc", &t.soc)]
        .into_iter()
        .enumerate()
    {
        let f = |x: &str| format!("trigger.{name}.{x}");
        let threshold = [("c0", tp.c0), ("c1", tp.c1), ("alpha", tp.alpha)];
        let certified_only = [
            ("sigma_inf", tp.sigma_inf),
            ("sigma0", tp.sigma0),
            ("sigma_decay", tp.sigma_decay),
            ("prediction_bound", tp.prediction_bound),
        ];
        if let Some(c) = resolved.as_ref().map(|r| r[e]) {
            for (field, v) in threshold {
                if let Some(v) = v {
                    p.add(
                        f(field),
                        v,
                        "not used by protocol = \"certified\" (its threshold is a share σ(t) of the funnel margin)",
                    );
                }
            }
            let est = if e == 0 {
                &s.estimator.power
            } else {
                &s.estimator.soc
            };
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
            continue;
        }
        for (field, v) in certified_only {
            if v.is_some() {
                p.add(f(field), "set", "only used by protocol = \"certified\"");
            }
        }
        // Eq. (10)/(19)'s threshold: needed by the exchange protocol, the self
        // trigger and the node baseline; the time-triggered modes do not use it.
        let uses_threshold = matches!(
            t.mode,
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
        match (t.mode, tp.h_bar) {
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
    let only = |p: &mut Problems, present: bool, field: &str, mode: &str| {
        if present {
            p.add(field, "set", format!("only used by mode = \"{mode}\""));
        }
    };
    match t.mode {
        TriggerMode::Periodic => match t.period {
            None => p.add(
                "trigger.period",
                "missing",
                "mode = \"periodic\" needs period",
            ),
            Some(period) => {
                p.finite_positive("trigger.period", period);
                let ticks = period / s.time.step;
                if period < s.time.step {
                    p.add(
                        "trigger.period",
                        period,
                        format!("must be ≥ time.step = {}", s.time.step),
                    );
                } else if (ticks - ticks.round()).abs() > 1e-9 * ticks {
                    p.add(
                        "trigger.period",
                        period,
                        format!(
                            "must be a whole number of time.step = {} (it is {ticks:.4} steps)",
                            s.time.step
                        ),
                    );
                }
            }
        },
        _ => only(&mut p, t.period.is_some(), "trigger.period", "periodic"),
    }
    if !matches!(t.mode, TriggerMode::Event | TriggerMode::SelfTriggered) {
        only(
            &mut p,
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
    if s.protocol() == Some(Protocol::Ideal) && !s.link_faults.is_empty() {
        p.add(
            "trigger.protocol",
            "\"ideal\"",
            "assumes the peer's estimate known at every tick, which [[link_fault]] takes away: the yardstick runs on lossless links only",
        );
    }
    if s.protocol() == Some(Protocol::Ideal) && t.peer_model.is_some() {
        p.add(
            "trigger.peer_model",
            "set",
            "not used by protocol = \"ideal\" (it knows the peer's estimate at every tick)",
        );
    }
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
        only(&mut p, t.rule.is_some(), "trigger.rule", "self");
        only(&mut p, t.xi_bar.is_some(), "trigger.xi_bar", "self");
    }
    match (t.mode, t.leader) {
        (TriggerMode::Node, None) => p.add(
            "trigger.leader",
            "missing",
            "mode = \"node\" needs the leader battery id",
        ),
        (TriggerMode::Node, Some(id)) if index_of(id).is_none() => {
            p.add("trigger.leader", id, "battery does not exist")
        }
        (TriggerMode::Node, Some(_)) => {}
        (_, leader) => only(&mut p, leader.is_some(), "trigger.leader", "node"),
    }
    p.finite_positive("allocation.epsilon", s.allocation.epsilon);
    if let Some(prio) = s.realtime.fifo_priority {
        p.check(
            (2..=99).contains(&prio),
            "realtime.fifo_priority",
            prio as f64,
            "SCHED_FIFO priority must lie in 2..=99 (agents run one below)",
        );
    }
    let sup = &s.supervision;
    p.check(
        sup.window_s.is_finite() && sup.window_s > 0.0,
        "supervision.window_s",
        sup.window_s,
        "the restart window must be a positive number of seconds",
    );
    p.check(
        sup.backoff_ms.is_finite() && (0.0..=60_000.0).contains(&sup.backoff_ms),
        "supervision.backoff_ms",
        sup.backoff_ms,
        "the restart backoff lies in 0..=60 000 ms",
    );
    for (k, spike) in s.realtime.plant_spikes.iter().enumerate() {
        let f = |x: &str| format!("realtime.plant_spike[{k}].{x}");
        p.check(
            spike.ms.is_finite() && spike.ms > 0.0 && spike.ms <= 10_000.0,
            &f("ms"),
            spike.ms,
            "a compute spike lasts more than 0 and at most 10 000 ms",
        );
        p.check(
            spike.tick < s.time.ticks(),
            &f("tick"),
            spike.tick as f64,
            "the spike must fall within the run's ticks",
        );
    }
    for (k, lf) in s.link_faults.iter().enumerate() {
        let f = |x: &str| format!("link_fault[{k}].{x}");
        for (name, prob) in [("drop", lf.drop), ("duplicate", lf.duplicate)] {
            p.check(
                (0.0..=1.0).contains(&prob),
                &f(name),
                prob,
                "a probability must lie in [0, 1]",
            );
        }
        if lf.delay_ticks + lf.jitter_ticks > 10_000 {
            p.add(
                f("delay_ticks"),
                lf.delay_ticks + lf.jitter_ticks,
                "delay + jitter must be ≤ 10000 ticks",
            );
        }
        if let Some([a, b]) = lf.link {
            let known = match (index_of(a), index_of(b)) {
                (Some(ia), Some(ib)) => edges.contains(&(ia.min(ib), ia.max(ib))),
                _ => false,
            };
            if !known {
                p.add(
                    f("link"),
                    format!("[{a}, {b}]"),
                    "not an edge of graph.edges",
                );
            }
        }
        if let (Some(from), Some(until)) = (lf.from, lf.until) {
            if until < from {
                p.add(
                    f("until"),
                    until,
                    format!("must not be before from = {from}"),
                );
            }
        }
    }

    // Derived facts and the step limit.
    let lambda_max = graph.laplacian_max_eigenvalue();
    let limit = step_limit(s, lambda_max);
    if s.time.step >= limit {
        p.add(
            "time.step",
            s.time.step,
            format!(
                "exceeds the stability limit {limit:.3e} (f·ρ∞²/(k·λmax(L)) with λmax = {lambda_max:.4} and f = {:.3} for a {}-tick exchange delay)",
                delay_factor(exchange_delay_ticks(s)),
                exchange_delay_ticks(s)
            ),
        );
    }

    if !p.0.is_empty() {
        return Err(ConfigError::Invalid {
            file: file.to_string(),
            problems: p.0,
        });
    }
    Ok(ValidScenario {
        diameter: graph.diameter().unwrap_or(0),
        mean_distance_factor: graph.mean_distance_factor().unwrap_or(0.0),
        laplacian_max_eigenvalue: lambda_max,
        step_limit: limit,
        certified: certified_params(&scenario),
        graph,
        ids,
        scenario,
    })
}
