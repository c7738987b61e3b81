//! Direct-forcing immersed boundary method (IBM) between Lagrangian markers on particle
//! outlines and the D2Q9 fluid: discrete delta kernels, interpolation of the fluid velocity
//! at the markers, the direct-forcing marker force, spreading of the force to the lattice,
//! multi-direct forcing iterations, and the hydrodynamic force and torque on each particle.
//!
//! This is step S9 of the coupling procedure (paper `000_58ec27f0118dc2e7`, Fig. 3) and
//! method step 2 of DESIGN.md. The module calls no MPI and depends on nothing else in
//! polylbm: it works on plain slices over one rank's rows, and documents which halo rows
//! the caller must exchange (see [`MultiDirectForcing`]).
//!
//! # Units
//! Lattice units throughout (h = Δt = 1, reference density 1), except the explicit
//! conversions in [`LatticeScales`]. Cell (i, j) has its centre at (i + ½, j + ½).
//!
//! # Determinism
//! Every floating-point sum runs in an order fixed by the marker order of [`MarkerSet`]
//! (particles by global id, then marker index) and by the stencil order of each marker, never
//! by ranks or threads, so force fields and particle loads are bit-identical for any slab
//! decomposition and any rayon thread count (tested in `tests/ibm_decomposition.rs`).

mod forcing;
mod grid;
mod kernel;
mod loads;
mod markers;

pub use forcing::{
    direct_forcing, velocity_correction, ForcingParams, ForcingReport, HomeForce, MarkerValues,
    MultiDirectForcing, StencilPlan, WindowFields,
};
pub use grid::{Grid, Rows, Slab};
pub use kernel::{DeltaKernel, Stencil1, MAX_SUPPORT};
pub use loads::{inside_row_sums, internal_fluid_load, particle_loads, HydroLoad, LatticeScales};
pub use markers::{
    closed_curve_arc_lengths, retract_polygon_markers, MarkerSet, ParticleMarkers,
    RETRACTION_MITER_LIMIT,
};

/// Errors of the IBM module (bad input from the caller; nothing here fails at run time
/// otherwise).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IbmError {
    /// A marker whose stencil touches the rank's own rows needs a row the window lacks.
    #[error(
        "IBM marker {marker} of particle {particle} needs global row {row}, which is not in \
         the window rows {window_y0}..{window_end}: the halo must be at least {halo} rows \
         (kernel support − 1) on each side of the own rows"
    )]
    WindowTooSmall {
        /// Marker index in the set.
        marker: usize,
        /// Global id of its particle.
        particle: u64,
        /// The missing global row.
        row: usize,
        /// First window row (unwrapped).
        window_y0: isize,
        /// One past the last window row (unwrapped).
        window_end: isize,
        /// Halo rows needed on each side.
        halo: usize,
    },
    /// Particle ids pushed out of order.
    #[error("IBM marker set: particle ids must increase, got {next} after {previous}")]
    ParticleOrder {
        /// The last id in the set.
        previous: u64,
        /// The id pushed.
        next: u64,
    },
    /// A slice has the wrong length.
    #[error("IBM: {what} has length {got}, expected {expected}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length required.
        expected: usize,
    },
    /// A marker position, velocity or arc length is not finite (or an arc length < 0).
    #[error("IBM: particle {particle} has a non-finite marker or a negative arc length")]
    BadMarker {
        /// Global id of the particle.
        particle: u64,
    },
    /// The lattice is narrower than the kernel support along a side.
    #[error("IBM: lattice {nx}x{ny} is smaller than the kernel support {support}")]
    GridTooSmall {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
        /// Kernel support.
        support: usize,
    },
    /// Own rows not inside the lattice, or the window does not contain them.
    #[error("IBM: own rows {own:?} must lie in 0..{ny} and inside the window {window:?}")]
    BadRows {
        /// Own rows given.
        own: Rows,
        /// Window given.
        window: Rows,
        /// Lattice rows.
        ny: usize,
    },
    /// Calls of [`MultiDirectForcing`] out of order.
    #[error("IBM: {0}")]
    Protocol(&'static str),
}
