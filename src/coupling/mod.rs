//! The time loop of the method (coupling procedure S1–S13 of the paper): DEM sub-cycles,
//! immersed boundary forcing, collision, streaming and boundary conditions, plus output
//! scheduling and run-time guards. Orchestrates `lbm`, `dem`, `ibm`, `parallel` and `io`.

pub mod balance;
pub mod checkpoint;
pub mod fluid;
pub mod particles;
pub mod signals;

pub use fluid::{FluidSlab, Operator};
pub mod run;

pub use run::{run, Outcome, Restart, RunError, RunOptions, RunReport, GIT_REV};
