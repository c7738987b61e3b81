//! Interpolation, direct forcing, spreading and multi-direct forcing on one rank's rows.
//!
//! # The scheme (lattice units, h = Δt = 1)
//! With u* = (Σ_i f_i c_i + F_body/2)/ρ the fluid velocity before the IBM force (Guo
//! forcing, so a force density f added to the cell shifts its velocity by f/(2ρ)):
//!
//! 1. interpolation (paper Eq. 14 kernel): U(X_b) = Σ_x u(x) D(x − X_b) h²;
//! 2. direct forcing (paper Eq. 17): F_b = 2 ρ_b (U_b − U(X_b)) / Δt;
//! 3. spreading (paper Eqs. 15–16): f(x) += Σ_b F_b D(x − X_b) s_b h;
//! 4. velocity correction: Δu(x) = f(x) / (2 ρ(x)), the change Guo's half-force term makes
//!    to the cell velocity; multi-direct forcing (Wang, Fan & Luo, Int. J. Multiphase Flow
//!    34 (2008) 283; Hayashi et al. 2012, cited by the paper) repeats 1–3 on u* + Δu.
//!
//! Paper Eqs. 15–16 spread the velocity difference ΔU_b and set f = 2ρΔu/Δt; spreading
//! F_b = 2ρ_b ΔU_b and dividing by 2ρ(x) is the same thing when ρ(x) = ρ_b, and keeps the
//! force (not the velocity) as the conserved, spread quantity.
//!
//! **Density in Eq. 17.** ρ_b is the density interpolated at the marker with the weights
//! normalised by their sum (so a marker near a wall still sees the local density), not the
//! reference density 1: the solver turns a force into a velocity change f/(2ρ(x)) with the
//! local ρ(x), so a force built from ρ_b produces the intended velocity change at the marker
//! also where the weakly compressible density departs from 1 (O(Ma²), a few per cent in
//! pressure-driven or high-Re flows); and F_b is then the momentum change of the fluid,
//! which is what the particle must feel. It costs one extra interpolation per step.
//!
//! # Files
//! - `mod.rs` (this file): the window fields, the direct-forcing formula (step 2), the
//!   velocity correction (step 4), the forcing parameters and reports;
//! - `stencil.rs`: [`StencilPlan`], each marker's kernel stencil resolved against the
//!   rank's rows (weights, cells, which markers are home here);
//! - `interpolation.rs`: step 1, the fluid velocity and density at the markers;
//! - `spreading.rs`: step 3, the marker forces spread to the lattice;
//! - `multi_direct.rs`: [`MultiDirectForcing`], the iterations of steps 1–4 per time step
//!   and the gain limit of crowded markers.

use serde::{Deserialize, Serialize};

use super::kernel::DeltaKernel;
use super::IbmError;

mod interpolation;
mod multi_direct;
mod spreading;
mod stencil;

pub use multi_direct::{MarkerValues, MultiDirectForcing};
pub use stencil::StencilPlan;

/// The fluid fields on a rank's window of rows (own rows plus halo, see
/// [`Slab`](crate::ibm::Slab)), row-major `window.ny × nx`, lattice units: the pre-IBM
/// velocity u* and the density ρ.
/// Halo rows must hold bit-exact copies of the owning rank's values.
#[derive(Clone, Copy, Debug)]
pub struct WindowFields<'a> {
    /// u*_x.
    pub ux: &'a [f64],
    /// u*_y.
    pub uy: &'a [f64],
    /// ρ.
    pub rho: &'a [f64],
}

impl WindowFields<'_> {
    /// Errors with [`IbmError::Length`] unless every field has `n` values (the window).
    pub(super) fn check(&self, n: usize) -> Result<(), IbmError> {
        for (what, s) in [
            ("window ux", self.ux),
            ("window uy", self.uy),
            ("window rho", self.rho),
        ] {
            if s.len() != n {
                return Err(IbmError::Length {
                    what,
                    got: s.len(),
                    expected: n,
                });
            }
        }
        Ok(())
    }
}

/// Direct-forcing marker force density (paper Eq. 17 with Δt = 1):
/// F_b = 2 ρ_b (U_b − U(X_b)), lattice units, from the marker density ρ_b, the desired
/// velocity U_b and the interpolated fluid velocity U(X_b).
#[inline]
pub fn direct_forcing(rho_b: f64, desired: [f64; 2], interpolated: [f64; 2]) -> [f64; 2] {
    [
        2.0 * rho_b * (desired[0] - interpolated[0]),
        2.0 * rho_b * (desired[1] - interpolated[1]),
    ]
}

/// Velocity correction of a force density under Guo forcing, Δu(x) = f(x) / (2 ρ(x))
/// (lattice units; the velocity the solver will compute is u* + Δu). All slices have the
/// same length.
pub fn velocity_correction(fx: &[f64], fy: &[f64], rho: &[f64], dux: &mut [f64], duy: &mut [f64]) {
    for ((((a, b), r), du), dv) in fx.iter().zip(fy).zip(rho).zip(dux).zip(duy) {
        *du = a / (2.0 * r);
        *dv = b / (2.0 * r);
    }
}

/// Parameters of (multi-)direct forcing, as read from a case file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForcingParams {
    /// Delta kernel.
    pub kernel: DeltaKernel,
    /// Maximum number of forcing iterations per time step (1 = plain direct forcing, the
    /// paper's choice; Wang et al. 2008 use a few).
    pub n_iter: usize,
    /// Stop early once the max marker slip |U_b − U(X_b)| (lattice units) is below this;
    /// 0 always runs `n_iter` iterations.
    pub tol: f64,
}

impl Default for ForcingParams {
    fn default() -> Self {
        ForcingParams {
            kernel: DeltaKernel::default(),
            n_iter: 1,
            tol: 0.0,
        }
    }
}

/// What a forcing run did: the global max slip before each iteration and after the last
/// (so `slip.len() == iterations + 1`), lattice units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForcingReport {
    /// Forcing iterations done.
    pub iterations: usize,
    /// Max |U_b − U(X_b)| over all markers with fluid support, before each iteration and
    /// after the last.
    pub slip: Vec<f64>,
}

/// A marker force this rank reports: the marker is identified by its particle's global id
/// and its index within the particle, so the particle owner can assemble all marker forces
/// of the particle in marker order (see [`crate::ibm::particle_loads`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HomeForce {
    /// Global particle id.
    pub particle: u64,
    /// Marker index within the particle.
    pub index: u32,
    /// Total marker force density F_b (sum over the forcing iterations), lattice units.
    pub force: [f64; 2],
}
