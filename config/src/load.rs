//! Local load profiles `D_i(t)`: the sum of a battery's [`LoadTerm`]s, compiled once
//! so evaluation on the plant tick is cheap. Every term is continuously
//! differentiable (Assumption 2 of the paper), including CSV series.

use crate::schema::LoadTerm;

/// A compiled `D_i(t)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadProfile {
    terms: Vec<Compiled>,
}

#[derive(Debug, Clone, PartialEq)]
enum Compiled {
    Constant(f64),
    Sine {
        amplitude: f64,
        omega: f64,
        phase: f64,
    },
    SmoothStep {
        height: f64,
        at: f64,
        width: f64,
    },
    Spline(HermiteSpline),
}

impl LoadProfile {
    pub fn new(terms: &[LoadTerm]) -> LoadProfile {
        let terms = terms
            .iter()
            .map(|t| match t {
                LoadTerm::Constant { value } => Compiled::Constant(*value),
                LoadTerm::Sine {
                    amplitude,
                    period,
                    phase,
                } => Compiled::Sine {
                    amplitude: *amplitude,
                    omega: std::f64::consts::TAU / period,
                    phase: *phase,
                },
                LoadTerm::SmoothStep { height, at, width } => Compiled::SmoothStep {
                    height: *height,
                    at: *at,
                    width: *width,
                },
                LoadTerm::Csv { points, .. } => Compiled::Spline(HermiteSpline::new(points)),
            })
            .collect();
        LoadProfile { terms }
    }

    /// `D_i(t)`.
    pub fn value(&self, t: f64) -> f64 {
        self.terms.iter().map(|c| c.value(t)).sum()
    }

    /// `dD_i/dt`.
    pub fn rate(&self, t: f64) -> f64 {
        self.terms.iter().map(|c| c.rate(t)).sum()
    }

    /// An upper bound on `sup_t |dD_i/dt|`: the sum of the terms' suprema (sine
    /// |a|ω, smooth step |h|/2w, spline: the largest |p′| of its cubic pieces).
    pub fn sup_rate(&self) -> f64 {
        self.terms.iter().map(Compiled::sup_rate).sum()
    }

    /// An upper bound on `sup_t |d²D_i/dt²|` where it exists (every term is C¹ and
    /// piecewise C², so a second difference over dt is bounded by dt² times this):
    /// sine |a|ω², smooth step (4/3√3)·|h|/(2w²), spline: the largest |p″| at the
    /// ends of its cubic pieces (p″ is linear on each).
    pub fn sup_accel(&self) -> f64 {
        self.terms.iter().map(Compiled::sup_accel).sum()
    }
}

impl Compiled {
    fn sup_rate(&self) -> f64 {
        match self {
            Compiled::Constant(_) => 0.0,
            Compiled::Sine {
                amplitude, omega, ..
            } => amplitude.abs() * omega.abs(),
            Compiled::SmoothStep { height, width, .. } => height.abs() / (2.0 * width.abs()),
            Compiled::Spline(s) => s.sup_rate(),
        }
    }
    fn sup_accel(&self) -> f64 {
        match self {
            Compiled::Constant(_) => 0.0,
            Compiled::Sine {
                amplitude, omega, ..
            } => amplitude.abs() * omega * omega,
            Compiled::SmoothStep { height, width, .. } => {
                4.0 / (3.0 * 3f64.sqrt()) * height.abs() / (2.0 * width * width)
            }
            Compiled::Spline(s) => s.sup_accel(),
        }
    }
    fn value(&self, t: f64) -> f64 {
        match self {
            Compiled::Constant(v) => *v,
            Compiled::Sine {
                amplitude,
                omega,
                phase,
            } => amplitude * (omega * t + phase).sin(),
            Compiled::SmoothStep { height, at, width } => {
                height * 0.5 * (1.0 + ((t - at) / width).tanh())
            }
            Compiled::Spline(s) => s.value(t),
        }
    }
    fn rate(&self, t: f64) -> f64 {
        match self {
            Compiled::Constant(_) => 0.0,
            Compiled::Sine {
                amplitude,
                omega,
                phase,
            } => amplitude * omega * (omega * t + phase).cos(),
            Compiled::SmoothStep { height, at, width } => {
                let th = ((t - at) / width).tanh();
                height * 0.5 * (1.0 - th * th) / width
            }
            Compiled::Spline(s) => s.rate(t),
        }
    }
}

/// Monotone piecewise-cubic Hermite interpolation (Fritsch–Carlson / PCHIP
/// tangents) with zero end slopes, held constant outside the data: C¹ everywhere
/// and free of overshoot between samples.
#[derive(Debug, Clone, PartialEq)]
pub struct HermiteSpline {
    t: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
}

impl HermiteSpline {
    /// `points` must have ≥ 2 entries with strictly increasing time (validated).
    pub fn new(points: &[(f64, f64)]) -> HermiteSpline {
        let t: Vec<f64> = points.iter().map(|p| p.0).collect();
        let y: Vec<f64> = points.iter().map(|p| p.1).collect();
        let n = t.len();
        let mut m = vec![0.0; n];
        if n >= 3 {
            for k in 1..n - 1 {
                let h0 = t[k] - t[k - 1];
                let h1 = t[k + 1] - t[k];
                let d0 = (y[k] - y[k - 1]) / h0;
                let d1 = (y[k + 1] - y[k]) / h1;
                m[k] = if d0 * d1 <= 0.0 {
                    0.0
                } else {
                    // Weighted harmonic mean (Fritsch–Butland), monotone-preserving.
                    3.0 * (h0 + h1) / ((2.0 * h1 + h0) / d0 + (h1 + 2.0 * h0) / d1)
                };
            }
        }
        HermiteSpline { t, y, m }
    }

    fn locate(&self, t: f64) -> Option<usize> {
        let n = self.t.len();
        if n < 2 || t <= self.t[0] || t >= self.t[n - 1] {
            return None;
        }
        Some(self.t.partition_point(|&x| x <= t) - 1)
    }

    pub fn value(&self, t: f64) -> f64 {
        if self.t.is_empty() {
            return 0.0;
        }
        let Some(k) = self.locate(t) else {
            return if t <= self.t[0] {
                self.y[0]
            } else {
                self.y[self.y.len() - 1]
            };
        };
        let h = self.t[k + 1] - self.t[k];
        let s = (t - self.t[k]) / h;
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        h00 * self.y[k] + h10 * h * self.m[k] + h01 * self.y[k + 1] + h11 * h * self.m[k + 1]
    }

    /// The pieces as (h, y0, y1, m0·h, m1·h).
    fn pieces(&self) -> impl Iterator<Item = (f64, f64, f64, f64, f64)> + '_ {
        (0..self.t.len().saturating_sub(1)).map(|k| {
            let h = self.t[k + 1] - self.t[k];
            (
                h,
                self.y[k],
                self.y[k + 1],
                self.m[k] * h,
                self.m[k + 1] * h,
            )
        })
    }

    /// `max |p′|` over the pieces: at a piece's ends or at the vertex of the
    /// quadratic p′(s) = (a s² + b s + c)/h.
    pub fn sup_rate(&self) -> f64 {
        self.pieces()
            .map(|(h, y0, y1, g0, g1)| {
                let a = 6.0 * y0 + 3.0 * g0 - 6.0 * y1 + 3.0 * g1;
                let b = -6.0 * y0 - 4.0 * g0 + 6.0 * y1 - 2.0 * g1;
                let at = |s: f64| ((a * s + b) * s + g0).abs() / h;
                let mut m = at(0.0).max(at(1.0));
                if a != 0.0 {
                    let v = -b / (2.0 * a);
                    if (0.0..=1.0).contains(&v) {
                        m = m.max(at(v));
                    }
                }
                m
            })
            .fold(0.0, f64::max)
    }

    /// `max |p″|` over the pieces (p″ is linear on a piece: its ends).
    pub fn sup_accel(&self) -> f64 {
        self.pieces()
            .map(|(h, y0, y1, g0, g1)| {
                let at0 = (-6.0 * y0 - 4.0 * g0 + 6.0 * y1 - 2.0 * g1).abs();
                let at1 = (6.0 * y0 + 2.0 * g0 - 6.0 * y1 + 4.0 * g1).abs();
                at0.max(at1) / (h * h)
            })
            .fold(0.0, f64::max)
    }

    pub fn rate(&self, t: f64) -> f64 {
        let Some(k) = self.locate(t) else {
            return 0.0;
        };
        let h = self.t[k + 1] - self.t[k];
        let s = (t - self.t[k]) / h;
        let s2 = s * s;
        let d00 = 6.0 * s2 - 6.0 * s;
        let d10 = 3.0 * s2 - 4.0 * s + 1.0;
        let d01 = -6.0 * s2 + 6.0 * s;
        let d11 = 3.0 * s2 - 2.0 * s;
        (d00 * self.y[k] + d01 * self.y[k + 1]) / h + d10 * self.m[k] + d11 * self.m[k + 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_interpolates_samples_and_is_c1_at_knots() {
        let pts = [(0.0, 1.0), (1.0, 2.0), (2.0, 1.5), (3.0, 3.0)];
        let s = HermiteSpline::new(&pts);
        for &(t, y) in &pts {
            assert!((s.value(t) - y).abs() < 1e-12, "value at knot {t}");
        }
        for &(t, _) in &pts[1..3] {
            let l = s.rate(t - 1e-9);
            let r = s.rate(t + 1e-9);
            assert!((l - r).abs() < 1e-6, "slope jump at {t}: {l} vs {r}");
        }
        // Zero end slopes make holding constant outside C¹ too.
        assert!(s.rate(1e-9).abs() < 1e-6 && s.rate(3.0 - 1e-9).abs() < 1e-6);
        assert_eq!(s.value(-1.0), 1.0);
        assert_eq!(s.value(9.0), 3.0);
    }

    #[test]
    fn spline_does_not_overshoot_monotone_data() {
        let s = HermiteSpline::new(&[(0.0, 0.0), (1.0, 0.0), (1.1, 1.0), (2.0, 1.0)]);
        for i in 0..=200 {
            let v = s.value(i as f64 * 0.01);
            assert!((-1e-12..=1.0 + 1e-12).contains(&v), "overshoot {v}");
        }
    }

    /// The bounds hold against a dense scan of |D′| and of the second difference
    /// that the certified protocol's prediction error is (b = dt²·sup|D̈|).
    #[test]
    fn sup_bounds_cover_a_dense_scan_and_are_tight() {
        let p = LoadProfile::new(&[
            LoadTerm::Sine {
                amplitude: 0.03,
                period: 1.1,
                phase: 0.3,
            },
            LoadTerm::SmoothStep {
                height: -0.02,
                at: 2.0,
                width: 0.05,
            },
            LoadTerm::Csv {
                file: String::new(),
                column: String::new(),
                points: vec![(0.0, 0.0), (1.0, 0.01), (1.5, 0.03), (3.0, -0.01)],
            },
        ]);
        let (sr, sa) = (p.sup_rate(), p.sup_accel());
        let dt = 1e-3;
        let (mut max_rate, mut max_second) = (0.0f64, 0.0f64);
        for i in 1..4000 {
            let t = i as f64 * 1e-3;
            max_rate = max_rate.max(p.rate(t).abs());
            let second = p.value(t + dt) - 2.0 * p.value(t) + p.value(t - dt);
            max_second = max_second.max(second.abs());
        }
        assert!(max_rate <= sr, "{max_rate} > {sr}");
        assert!(
            max_second <= dt * dt * sa,
            "{max_second} > {}",
            dt * dt * sa
        );
        // Each term alone is tight (a sum of suprema need not be reached together).
        let sine = LoadProfile::new(&[LoadTerm::Sine {
            amplitude: 0.03,
            period: 1.1,
            phase: 0.3,
        }]);
        let scan = (0..20000)
            .map(|i| sine.rate(i as f64 * 1e-4).abs())
            .fold(0.0, f64::max);
        assert!(scan > 0.999 * sine.sup_rate());
    }

    #[test]
    fn rates_match_finite_differences() {
        let p = LoadProfile::new(&[
            LoadTerm::Constant { value: 0.1 },
            LoadTerm::Sine {
                amplitude: 0.03,
                period: 1.1,
                phase: 0.3,
            },
            LoadTerm::SmoothStep {
                height: 0.02,
                at: 2.0,
                width: 0.05,
            },
            LoadTerm::Csv {
                file: String::new(),
                column: String::new(),
                points: vec![(0.0, 0.0), (1.0, 0.01), (3.0, -0.01)],
            },
        ]);
        for i in 1..300 {
            let t = i as f64 * 0.01;
            let fd = (p.value(t + 1e-6) - p.value(t - 1e-6)) / 2e-6;
            assert!(
                (fd - p.rate(t)).abs() < 1e-5,
                "t={t}: {fd} vs {}",
                p.rate(t)
            );
        }
    }
}
