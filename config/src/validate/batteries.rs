//! The batteries: the SoC floor a1, how many there are, each one's id, initial
//! SoC, time scale, capacity and agent program, and the terms of its local load.

use super::{Problems, MAX_BATTERIES};
use crate::schema::{Battery, LoadTerm};

/// The SoC floor `a1` of Assumption 1 lies strictly between 0 and 1.
pub(super) fn check_soc_floor(p: &mut Problems, soc_floor: f64) {
    p.check(
        soc_floor > 0.0 && soc_floor < 1.0,
        "soc_floor",
        soc_floor,
        "a1 must lie in (0, 1)",
    );
}

/// Checks `[[battery]]` and returns the ids by index (file order, every battery,
/// duplicates included, so indices match the file).
pub(super) fn check_batteries(p: &mut Problems, batteries: &[Battery]) -> Vec<u32> {
    if batteries.is_empty() {
        p.add("battery", "[]", "at least one battery is required");
    }
    if batteries.len() > MAX_BATTERIES {
        p.add(
            "battery",
            batteries.len(),
            format!("at most {MAX_BATTERIES} batteries are supported"),
        );
    }
    let mut ids: Vec<u32> = Vec::new();
    for (i, b) in batteries.iter().enumerate() {
        check_battery(p, i, b, &ids);
        ids.push(b.id);
        check_load_terms(p, i, &b.load);
    }
    ids
}

/// One battery's own fields; `earlier` holds the ids of the batteries before it.
fn check_battery(p: &mut Problems, i: usize, b: &Battery, earlier: &[u32]) {
    let f = |x: &str| format!("battery[{i}].{x}");
    if b.id == 0 || b.id as usize > MAX_BATTERIES {
        p.add(f("id"), b.id, format!("must be in 1..={MAX_BATTERIES}"));
    }
    if earlier.contains(&b.id) {
        p.add(f("id"), b.id, "duplicate battery id");
    }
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
}

/// The terms of battery `i`'s local load `D_i(t)`: finite coefficients, positive
/// periods and widths, CSV series loaded.
fn check_load_terms(p: &mut Problems, i: usize, load: &[LoadTerm]) {
    for (ti, term) in load.iter().enumerate() {
        let g = |x: &str| format!("battery[{i}].load[{ti}].{x}");
        let finite = |p: &mut Problems, name: &str, v: f64| {
            p.check(v.is_finite(), &g(name), v, "must be a finite number");
        };
        match term {
            LoadTerm::Constant { value } => finite(p, "value", *value),
            LoadTerm::Sine {
                amplitude,
                period,
                phase,
            } => {
                finite(p, "amplitude", *amplitude);
                finite(p, "phase", *phase);
                p.finite_positive(&g("period"), *period);
            }
            LoadTerm::SmoothStep { height, at, width } => {
                finite(p, "height", *height);
                finite(p, "at", *at);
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
