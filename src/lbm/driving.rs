//! Time-dependent driving: waveforms that scale an inlet's or a moving wall's velocity and
//! the uniform body force in time (pulsatile and tidal flows, start-up and stop
//! transients, oscillating walls), beside the inlets' smooth `ramp`.
//!
//! A waveform is a dimensionless factor a(t) of the simulated time t (s). It multiplies the
//! velocity or the body force the case gives:
//!
//! * `sine`: a(t) = mean + amplitude · sin(2π t / period + phase), phase in radians
//!   (phase = π/2 gives a cosine);
//! * `table`: (t_k, a_k) pairs, t strictly increasing, a(t) linear between neighbouring
//!   pairs; before the first time a(t) = a_0 and after the last a(t) = a_last (the end
//!   values are held).
//!
//! Times are evaluated from the step number and Δt only (t = n Δt, or (n − ½) Δt for the
//! boundaries, see [`Driving`]), so a restart gives the same bits, and every rank and
//! thread the same value.

use serde::{Deserialize, Serialize};

use super::boundary::{Side, Sides};

/// A dimensionless factor a(t) of the simulated time t (s); see the module doc.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Waveform {
    /// a(t) = mean + amplitude · sin(2π t / period + phase).
    Sine {
        /// Period (s), > 0.
        period: f64,
        /// Phase (radians) at t = 0.
        #[serde(default)]
        phase: f64,
        /// Mean of the factor.
        #[serde(default)]
        mean: f64,
        /// Amplitude of the factor.
        amplitude: f64,
    },
    /// Piecewise linear through `points` = [[t (s), a], …]; the end values are held
    /// outside.
    Table {
        /// (t, a) pairs, t strictly increasing.
        points: Vec<[f64; 2]>,
    },
}

impl Waveform {
    /// The factor at time `t` (s).
    pub fn at(&self, t: f64) -> f64 {
        match self {
            Waveform::Sine {
                period,
                phase,
                mean,
                amplitude,
            } => mean + amplitude * (std::f64::consts::TAU * t / period + phase).sin(),
            Waveform::Table { points } => {
                let (first, last) = (points[0], points[points.len() - 1]);
                if t <= first[0] {
                    return first[1];
                }
                if t >= last[0] {
                    return last[1];
                }
                // The segment [t_k, t_{k+1}) holding t (points are few: a linear scan).
                let k = points.windows(2).position(|w| t < w[1][0]).unwrap_or(0);
                let ([t0, a0], [t1, a1]) = (points[k], points[k + 1]);
                a0 + (a1 - a0) * (t - t0) / (t1 - t0)
            }
        }
    }

    /// Check the parameters; `Err` is the reason, for a message naming the key.
    pub fn check(&self) -> Result<(), String> {
        match self {
            Waveform::Sine {
                period,
                phase,
                mean,
                amplitude,
            } => {
                if !(period.is_finite() && *period > 0.0) {
                    return Err(format!("period = {period}: must be a positive number (s)"));
                }
                if ![phase, mean, amplitude].iter().all(|v| v.is_finite()) {
                    return Err("phase, mean and amplitude must be finite".into());
                }
            }
            Waveform::Table { points } => {
                if points.is_empty() {
                    return Err("points is empty: give at least one [t, value] pair".into());
                }
                if let Some(p) = points
                    .iter()
                    .find(|p| !(p[0].is_finite() && p[1].is_finite()))
                {
                    return Err(format!("point [{}, {}] is not finite", p[0], p[1]));
                }
                if let Some(w) = points.windows(2).find(|w| w[1][0] <= w[0][0]) {
                    return Err(format!(
                        "times must increase strictly: {} is followed by {}",
                        w[0][0], w[1][0]
                    ));
                }
            }
        }
        Ok(())
    }

    /// The largest |a(t)| over all t (for the Mach estimate of `polylbm check`).
    pub fn max_abs(&self) -> f64 {
        match self {
            Waveform::Sine {
                mean, amplitude, ..
            } => mean.abs() + amplitude.abs(),
            Waveform::Table { points } => points.iter().map(|p| p[1].abs()).fold(0.0, f64::max),
        }
    }

    /// One line for `polylbm check`.
    pub fn describe(&self) -> String {
        match self {
            Waveform::Sine {
                period,
                phase,
                mean,
                amplitude,
            } => format!("× ({mean} + {amplitude}·sin(2π t/{period} s + {phase}))"),
            Waveform::Table { points } => format!(
                "× table of {} (t, value) points from t = {} s to {} s, linear, ends held",
                points.len(),
                points[0][0],
                points[points.len() - 1][0]
            ),
        }
    }
}

/// The time-dependent part of the fluid's driving: the waveform of each side (left, right,
/// bottom, top; only moving walls and velocity inlets have one) and of the body force,
/// with the time step that turns step numbers into times.
///
/// Time levels (the stored state after n steps is the post-collision f* of step n; the
/// fields seen after step n, which step n + 1 collides, are those at t_n = n Δt):
/// * the body force of the collision of step n + 1, and the half-force shift
///   u = (Σ f c + F/2)/ρ of the fields after step n, use g · a(t_n);
/// * the halo filled after step n sets the populations that stream into the state at t_n
///   across the boundary; half-way bounce-back reflects them at the wall half a step
///   earlier, so a side's velocity is u · a(t_n − Δt/2) (times the inlet's ramp, which
///   keeps its own step count).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Driving {
    /// Time step (s).
    pub dt: f64,
    /// Waveforms of the sides (left, right, bottom, top).
    pub sides: [Option<Waveform>; 4],
    /// Waveform of the body force.
    pub body_force: Option<Waveform>,
}

impl Driving {
    /// Whether anything depends on time through a waveform.
    pub fn is_steady(&self) -> bool {
        self.body_force.is_none() && self.sides.iter().all(Option::is_none)
    }

    /// The body force after `n` steps: `g` · a(n Δt), or `g` itself without a waveform.
    pub fn body_force(&self, g: [f64; 2], n: u64) -> [f64; 2] {
        match &self.body_force {
            None => g,
            Some(w) => {
                let a = w.at(n as f64 * self.dt);
                [g[0] * a, g[1] * a]
            }
        }
    }

    /// The sides for the halo filled after `n` steps: the ramp at step n + 1 as before
    /// ([`Sides::at_step`]), then each waveform's factor at (n − ½) Δt.
    pub fn sides(&self, base: &Sides, n: u64) -> Sides {
        let mut s = base.at_step(n + 1);
        if self.sides.iter().all(Option::is_none) {
            return s;
        }
        let t = (n as f64 - 0.5) * self.dt;
        for (side, wave) in [&mut s.left, &mut s.right, &mut s.bottom, &mut s.top]
            .into_iter()
            .zip(&self.sides)
        {
            if let Some(w) = wave {
                let a = w.at(t);
                match side {
                    Side::MovingWall { u } | Side::VelocityInlet { u, .. } => {
                        *u = [u[0] * a, u[1] * a];
                    }
                    _ => {}
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_and_holds_the_ends() {
        let w = Waveform::Table {
            points: vec![[1.0, 2.0], [2.0, 4.0], [4.0, 0.0]],
        };
        assert_eq!(w.at(0.0), 2.0);
        assert_eq!(w.at(1.0), 2.0);
        assert_eq!(w.at(1.5), 3.0);
        assert_eq!(w.at(3.0), 2.0);
        assert_eq!(w.at(4.0), 0.0);
        assert_eq!(w.at(9.0), 0.0);
        assert!(w.check().is_ok());
        let bad = Waveform::Table {
            points: vec![[1.0, 2.0], [1.0, 4.0]],
        };
        assert!(bad.check().unwrap_err().contains("increase"));
    }

    #[test]
    fn sine_has_its_mean_amplitude_and_phase() {
        let w = Waveform::Sine {
            period: 2.0,
            phase: std::f64::consts::FRAC_PI_2,
            mean: 1.0,
            amplitude: 0.5,
        };
        assert!((w.at(0.0) - 1.5).abs() < 1e-15);
        assert!((w.at(1.0) - 0.5).abs() < 1e-15);
        assert!((w.at(0.5) - 1.0).abs() < 1e-15);
        assert_eq!(w.max_abs(), 1.5);
    }

    #[test]
    fn steady_driving_leaves_the_sides_and_force_as_they_are() {
        let d = Driving {
            dt: 0.1,
            ..Default::default()
        };
        let base = Sides {
            left: Side::VelocityInlet {
                u: [0.1, 0.0],
                parabolic: false,
                ramp_steps: 10.0,
            },
            right: Side::PressureOutlet { rho: 1.0 },
            bottom: Side::Wall,
            top: Side::Wall,
        };
        assert_eq!(d.sides(&base, 3), base.at_step(4));
        assert_eq!(d.body_force([1e-5, 0.0], 7), [1e-5, 0.0]);
    }
}
