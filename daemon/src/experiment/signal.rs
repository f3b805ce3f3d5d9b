//! Reference signals with analytic first and second derivatives, shaped by the ramp window.
//! Evaluation allocates nothing, so it runs inside the control cycle.

use std::f64::consts::{PI, TAU};

use super::spec::{Excitation, ExperimentSpec};

/// Value and first two time derivatives of a signal at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ref {
    /// Value.
    pub x: f64,
    /// First derivative.
    pub xd: f64,
    /// Second derivative.
    pub xdd: f64,
}

/// The experiment's reference r(t) = w(t)·s(t), w the raised-cosine ramp window.
#[derive(Debug, Clone)]
pub struct Reference {
    spec: ExperimentSpec,
}

impl Reference {
    /// The reference of an experiment.
    pub fn new(spec: &ExperimentSpec) -> Self {
        Self { spec: spec.clone() }
    }

    /// r, ṙ, r̈ at time `t` from the experiment start (zero outside [0, duration]).
    pub fn at(&self, t: f64) -> Ref {
        let d = self.spec.duration_s;
        if !(0.0..=d).contains(&t) {
            return Ref::default();
        }
        let s = raw(&self.spec.excitation, t, d);
        let w = window(t, d, self.spec.ramp_s);
        Ref {
            x: w.x * s.x,
            xd: w.xd * s.x + w.x * s.xd,
            xdd: w.xdd * s.x + 2.0 * w.xd * s.xd + w.x * s.xdd,
        }
    }
}

fn sine(amp: f64, omega: f64, phase: f64, t: f64) -> Ref {
    let (s, c) = (omega * t + phase).sin_cos();
    Ref {
        x: amp * s,
        xd: amp * omega * c,
        xdd: -amp * omega * omega * s,
    }
}

fn raw(e: &Excitation, t: f64, duration: f64) -> Ref {
    let mut r = Ref::default();
    let mut add = |p: Ref| {
        r.x += p.x;
        r.xd += p.xd;
        r.xdd += p.xdd;
    };
    match e {
        Excitation::Multisine { components, offset } => {
            add(Ref {
                x: *offset,
                ..Ref::default()
            });
            for c in components {
                add(sine(c.amplitude, TAU * c.freq_hz, c.phase_rad, t));
            }
        }
        Excitation::Fourier {
            base_freq_hz,
            a,
            b,
            offset,
        } => {
            add(Ref {
                x: *offset,
                ..Ref::default()
            });
            let wf = TAU * base_freq_hz;
            for (l, (&al, &bl)) in a.iter().zip(b).enumerate() {
                let w = wf * (l as f64 + 1.0);
                add(sine(al / w, w, 0.0, t));
                add(sine(-bl / w, w, PI / 2.0, t));
            }
        }
        Excitation::Chirp {
            f0_hz,
            f1_hz,
            amplitude,
            offset,
        } => {
            // phase φ(t) = 2π (f0 t + ½ k t²), k = (f1 − f0)/T
            let k = (f1_hz - f0_hz) / duration;
            let phi = TAU * (f0_hz * t + 0.5 * k * t * t);
            let phid = TAU * (f0_hz + k * t);
            let phidd = TAU * k;
            let (s, c) = phi.sin_cos();
            add(Ref {
                x: offset + amplitude * s,
                xd: amplitude * c * phid,
                xdd: amplitude * (-s * phid * phid + c * phidd),
            });
        }
        Excitation::Steps {
            levels,
            step_s,
            transition_s,
        } => {
            let n = levels.len();
            let i = ((t / step_s).floor() as usize).min(n - 1);
            let level = levels[i];
            let into = t - i as f64 * step_s;
            if i == 0 || into >= *transition_s || *transition_s == 0.0 {
                add(Ref {
                    x: level,
                    ..Ref::default()
                });
            } else {
                // Raised-cosine blend from the previous level over `transition_s`.
                let prev = levels[i - 1];
                let h = level - prev;
                let a = PI / transition_s;
                let (s, c) = (a * into).sin_cos();
                add(Ref {
                    x: prev + h * 0.5 * (1.0 - c),
                    xd: h * 0.5 * a * s,
                    xdd: h * 0.5 * a * a * c,
                });
            }
        }
    }
    r
}

fn window(t: f64, d: f64, ramp: f64) -> Ref {
    let one = Ref {
        x: 1.0,
        xd: 0.0,
        xdd: 0.0,
    };
    if ramp <= 0.0 {
        return one;
    }
    let a = PI / ramp;
    if t < ramp {
        let (s, c) = (a * t).sin_cos();
        Ref {
            x: 0.5 - 0.5 * c,
            xd: 0.5 * a * s,
            xdd: 0.5 * a * a * c,
        }
    } else if t > d - ramp {
        let u = d - t;
        let (s, c) = (a * u).sin_cos();
        Ref {
            x: 0.5 - 0.5 * c,
            xd: -0.5 * a * s,
            xdd: 0.5 * a * a * c,
        }
    } else {
        one
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::spec::Mode;
    use leg_estimator::excitation::Sine;

    fn spec(e: Excitation) -> ExperimentSpec {
        ExperimentSpec {
            name: "t".into(),
            duration_s: 10.0,
            ramp_s: 1.5,
            mode: Mode::Position,
            excitation: e,
            position: Default::default(),
            segments: Default::default(),
        }
    }

    fn check_derivatives(r: &Reference) {
        let h = 1e-5;
        for i in 1..999 {
            let t = i as f64 * 0.01 + 0.0013;
            let (a, b, c) = (r.at(t - h), r.at(t), r.at(t + h));
            let xd = (c.x - a.x) / (2.0 * h);
            let xdd = (c.xd - a.xd) / (2.0 * h);
            assert!(
                (xd - b.xd).abs() < 1e-5 * (1.0 + b.xd.abs()),
                "ṙ at {t}: {xd} vs {}",
                b.xd
            );
            assert!(
                (xdd - b.xdd).abs() < 1e-4 * (1.0 + b.xdd.abs()),
                "r̈ at {t}: {xdd} vs {}",
                b.xdd
            );
        }
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        check_derivatives(&Reference::new(&spec(Excitation::Multisine {
            components: vec![
                Sine {
                    freq_hz: 0.4,
                    amplitude: 0.3,
                    phase_rad: 0.2,
                },
                Sine {
                    freq_hz: 1.7,
                    amplitude: 0.1,
                    phase_rad: 0.0,
                },
            ],
            offset: 0.1,
        })));
        check_derivatives(&Reference::new(&spec(Excitation::Fourier {
            base_freq_hz: 0.2,
            a: vec![0.3, -0.2, 0.1],
            b: vec![0.1, 0.2, -0.05],
            offset: 0.0,
        })));
        check_derivatives(&Reference::new(&spec(Excitation::Chirp {
            f0_hz: 0.2,
            f1_hz: 2.0,
            amplitude: 0.3,
            offset: 0.0,
        })));
        check_derivatives(&Reference::new(&spec(Excitation::Steps {
            levels: vec![0.0, 0.3, -0.2, 0.1],
            step_s: 2.5,
            transition_s: 0.4,
        })));
    }

    #[test]
    fn ramps_start_and_end_at_rest() {
        let r = Reference::new(&spec(Excitation::Chirp {
            f0_hz: 0.5,
            f1_hz: 1.0,
            amplitude: 0.4,
            offset: 0.2,
        }));
        for t in [0.0, 10.0] {
            let v = r.at(t);
            assert!(v.x.abs() < 1e-12 && v.xd.abs() < 1e-12, "at {t}: {v:?}");
        }
        assert_eq!(r.at(-1.0), Ref::default());
        assert_eq!(r.at(11.0), Ref::default());
    }
}
