//! Physical (SI) → lattice units.
//!
//! Lattice units take h = Δt = 1 and the reference density ρ_f = 1. With τ and ν given,
//! ν = (τ − ½) h²/(3 Δt) (paper Eq. 12 with c_s² = c²/3) fixes Δt = (τ − ½) h²/(3ν).
//! Then a velocity converts by Δt/h, an acceleration by Δt²/h and a pressure by
//! Δt²/(ρ_f h²).

use super::{Case, CollisionKind, ConfigError, Initial, SideSpec, StorageKind, StreamingKind};
use crate::lbm::driving::{Driving, Waveform};
use crate::lbm::sponge::Sponge;
use crate::lbm::{Side, Sides};

/// Lattice parameters derived from a case.
#[derive(Clone, Debug)]
pub struct Derived {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Lattice spacing (m).
    pub h: f64,
    /// Time step (s).
    pub dt: f64,
    /// Relaxation time.
    pub tau: f64,
    /// Lattice viscosity (τ − ½)/3.
    pub nu_lattice: f64,
    /// Lattice speed h/Δt (m/s): a lattice velocity 1 is this many m/s.
    pub c: f64,
    /// Steps to reach `time.end` (rounded up).
    pub steps: u64,
    /// Steps between field snapshots (None: only the last).
    pub output_every: Option<u64>,
    /// Body acceleration in lattice units (force density on ρ = 1).
    pub body_force: [f64; 2],
    /// Boundary sides in lattice units.
    pub sides: Sides,
    /// The waveforms of the sides and the body force ([`Driving`]: steady when none).
    pub driving: Driving,
    /// Absorbing layers, lattice units (`boundary.sponge`).
    pub sponge: Option<Sponge>,
    /// Largest velocity the case sets or implies (m/s) and where it comes from.
    pub u_max: (f64, &'static str),
    /// Mach number u_max/c_s in lattice units.
    pub mach: f64,
    /// Reynolds number u_max L/ν with L the narrower domain side.
    pub reynolds: f64,
    /// Number of cells.
    pub cells: u64,
    /// Memory of the populations (both lattices with two-lattice streaming, one in place;
    /// 8 B per value, 4 B with `fluid.storage = "f32"`),
    /// all ranks (bytes).
    pub memory_bytes: u64,
    /// Collision operator.
    pub collision: CollisionKind,
    /// Streaming scheme.
    pub streaming: StreamingKind,
    /// Population storage.
    pub storage: StorageKind,
}

impl Derived {
    /// Convert a velocity (m/s) to lattice units.
    pub fn vel(&self, u: f64) -> f64 {
        u * self.dt / self.h
    }

    /// Derive the lattice parameters of a validated case.
    pub fn new(case: &Case) -> Result<Self, ConfigError> {
        let d = &case.domain;
        let f = &case.fluid;
        let h =
            d.h.expect("validated: domain.h is present when the fluid is on");
        let nx = (d.lx / h).round() as usize;
        let ny = (d.ly / h).round() as usize;
        let dt = (f.tau - 0.5) * h * h / (3.0 * f.nu);
        let c = h / dt;
        let steps = (case.time.end / dt - 1e-9).ceil().max(1.0) as u64;
        let output_every = if case.output.interval > 0.0 {
            Some(((case.output.interval / dt).round() as u64).max(1))
        } else {
            None
        };
        let acc = dt * dt / h;
        let body_force = [f.body_force[0] * acc, f.body_force[1] * acc];
        let conv = |s: &SideSpec| -> Side {
            match *s {
                SideSpec::Periodic => Side::Periodic,
                SideSpec::Wall => Side::Wall,
                SideSpec::MovingWall { velocity, .. } => Side::MovingWall {
                    u: [velocity[0] / c, velocity[1] / c],
                },
                SideSpec::VelocityInlet {
                    velocity,
                    profile,
                    ramp,
                    ..
                } => Side::VelocityInlet {
                    u: [velocity[0] / c, velocity[1] / c],
                    parabolic: profile == super::Profile::Parabolic,
                    ramp_steps: (ramp / dt).round(),
                },
                SideSpec::PressureOutlet { pressure } => Side::PressureOutlet {
                    rho: 1.0 + 3.0 * pressure * dt * dt / (f.rho * h * h),
                },
            }
        };
        let b = &case.boundary;
        let sides = Sides {
            left: conv(&b.left),
            right: conv(&b.right),
            bottom: conv(&b.bottom),
            top: conv(&b.top),
        };
        let wave = |s: &SideSpec| match s {
            SideSpec::MovingWall { waveform, .. } | SideSpec::VelocityInlet { waveform, .. } => {
                waveform.clone()
            }
            _ => None,
        };
        let driving = Driving {
            dt,
            sides: [wave(&b.left), wave(&b.right), wave(&b.bottom), wave(&b.top)],
            body_force: f.body_force_waveform.clone(),
        };
        let sponge = b
            .sponge
            .as_ref()
            .filter(|sp| !sp.sides.is_empty())
            .map(|sp| {
                let mut on = [false; 4];
                for s in &sp.sides {
                    on[s.index()] = true;
                }
                Sponge {
                    width: sp.width,
                    strength: sp.strength,
                    sides: on,
                }
            });
        // Largest velocity set by the case, then the one implied by the body force.
        let mut u_set: (f64, &'static str) = (0.0, "fluid at rest");
        let norm = |v: [f64; 2]| v[0].hypot(v[1]);
        for (s, key) in [
            (&b.left, "boundary.left.velocity"),
            (&b.right, "boundary.right.velocity"),
            (&b.bottom, "boundary.bottom.velocity"),
            (&b.top, "boundary.top.velocity"),
        ] {
            if let SideSpec::MovingWall {
                velocity, waveform, ..
            }
            | SideSpec::VelocityInlet {
                velocity, waveform, ..
            } = s
            {
                // With a waveform, the largest |a(t)| times the velocity.
                let u = norm(*velocity) * waveform.as_ref().map_or(1.0, |w| w.max_abs());
                if u > u_set.0 {
                    u_set = (u, key);
                }
            }
        }
        match &case.initial {
            Initial::Uniform { velocity } if norm(*velocity) > u_set.0 => {
                u_set = (norm(*velocity), "initial.velocity")
            }
            Initial::TaylorGreen { u0 } if u0.abs() > u_set.0 => u_set = (u0.abs(), "initial.u0"),
            _ => {}
        }
        let mach_of = |u: f64| u * dt / h * 3f64.sqrt();
        let mach_set = mach_of(u_set.0);
        if mach_set > case.limits.mach {
            return Err(ConfigError::Invalid {
                key: u_set.1.to_string(),
                value: format!("{} m/s", u_set.0),
                reason: format!(
                    "lattice Mach number {mach_set:.3} exceeds limits.mach = {} \
                     (lower the velocity, refine domain.h or lower fluid.tau)",
                    case.limits.mach
                ),
            });
        }
        // Body-force-driven channel: Poiseuille peak g W²/(8ν) across the walls
        // perpendicular to the force; free acceleration g·T when nothing stops it.
        let g = f.body_force;
        let walls_x = !b.left_is_periodic();
        let walls_y = !b.bottom_is_periodic();
        let steady = |g: [f64; 2]| {
            let ux = if g[0] == 0.0 {
                0.0
            } else if walls_y {
                g[0].abs() * d.ly * d.ly / (8.0 * f.nu)
            } else {
                g[0].abs() * case.time.end
            };
            let uy = if g[1] == 0.0 {
                0.0
            } else if walls_x {
                g[1].abs() * d.lx * d.lx / (8.0 * f.nu)
            } else {
                g[1].abs() * case.time.end
            };
            ux.hypot(uy)
        };
        let scaled = |g: [f64; 2], a: f64| [g[0] * a, g[1] * a];
        let u_bf = match &f.body_force_waveform {
            None => steady(g),
            // The mean part as steady; the oscillating part at most the steady peak and at
            // most 1.1 |g|/ω (the inviscid amplitude g/ω, with the ≤ 10 % overshoot of the
            // Womersley profile's Stokes layers; Womersley 1955, J. Physiol. 127, 553).
            Some(Waveform::Sine {
                mean,
                amplitude,
                period,
                ..
            }) => {
                let osc = steady(scaled(g, amplitude.abs()))
                    .min(1.1 * amplitude.abs() * g[0].hypot(g[1]) * period / std::f64::consts::TAU);
                steady(scaled(g, mean.abs())) + osc
            }
            Some(w) => steady(scaled(g, w.max_abs())),
        };
        let u_max = if u_bf > u_set.0 {
            (u_bf, "fluid.body_force (estimate)")
        } else {
            u_set
        };
        let cells = (nx as u64) * (ny as u64);
        Ok(Self {
            nx,
            ny,
            h,
            dt,
            tau: f.tau,
            nu_lattice: (f.tau - 0.5) / 3.0,
            c,
            steps,
            output_every,
            body_force,
            sides,
            driving,
            sponge,
            u_max,
            mach: mach_of(u_max.0),
            reynolds: u_max.0 * d.lx.min(d.ly) / f.nu,
            cells,
            memory_bytes: cells * population_bytes(f.streaming, f.storage),
            collision: f.collision,
            streaming: f.streaming,
            storage: f.storage,
        })
    }
}

impl From<StreamingKind> for crate::lbm::Streaming {
    fn from(k: StreamingKind) -> Self {
        match k {
            StreamingKind::TwoLattice => Self::TwoLattice,
            StreamingKind::InPlace => Self::InPlace,
        }
    }
}

impl From<StorageKind> for crate::lbm::Precision {
    fn from(k: StorageKind) -> Self {
        match k {
            StorageKind::F64 => Self::F64,
            StorageKind::F32 => Self::F32,
        }
    }
}

/// Bytes of populations per cell (halo and padding excluded) for a scheme and storage
/// ([`crate::lbm::Populations::bytes_per_cell`]).
pub fn population_bytes(streaming: StreamingKind, storage: StorageKind) -> u64 {
    crate::lbm::Populations::bytes_per_cell(streaming.into(), storage.into()) as u64
}

impl super::Boundary {
    /// Left/right periodic.
    pub fn left_is_periodic(&self) -> bool {
        matches!(self.left, SideSpec::Periodic)
    }
    /// Bottom/top periodic.
    pub fn bottom_is_periodic(&self) -> bool {
        matches!(self.bottom, SideSpec::Periodic)
    }
}
