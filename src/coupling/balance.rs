//! Load balance of the row slabs: with particles, the rows near them cost more than plain
//! fluid rows (IBM stencils, the inside-fluid sums), so a fixed even split leaves the
//! rank holding the particles doing most of the work. Every `balance.every` steps the
//! rows are re-split by a cost model, 1 per cell plus `balance.particle_cell_cost` per
//! cell of a particle's IBM box ([`ParticleCoupling::row_costs`]), and the populations
//! and particles move to their new ranks. The cost depends only on the particles'
//! positions, so every rank computes the same split; the results do not depend on the
//! split at all (bit-identical on any rank count), only the speed does.

use mpi::topology::SimpleCommunicator;

use super::fluid::FluidSlab;
use super::particles::ParticleCoupling;
use crate::config::Case;
use crate::lbm::RowSpans;
use crate::parallel::{self, balanced_starts, imbalance, Decomposition};

/// What a re-split did (for the log).
#[derive(Clone, Debug, PartialEq)]
pub struct Resplit {
    /// Largest slab cost over the mean before and after.
    pub imbalance: (f64, f64),
    /// The new first row of every rank, then the row count.
    pub starts: Vec<usize>,
}

/// Re-split the rows when the cost-balanced split beats the current one by more than
/// `balance.tolerance`; returns what changed. Collective.
pub fn rebalance(
    world: &SimpleCommunicator,
    case: &Case,
    decomp: &mut Decomposition,
    slab: &mut FluidSlab,
    pc: &mut ParticleCoupling,
    near: &mut RowSpans,
) -> Option<Resplit> {
    if decomp.size < 2 {
        return None;
    }
    let local = pc.row_costs(decomp, case.balance.particle_cell_cost, near);
    let cost = parallel::all_gather_rows(world, &local);
    let starts = balanced_starts(&cost, decomp.size);
    let (now, best) = (imbalance(&cost, decomp.starts()), imbalance(&cost, &starts));
    if starts == decomp.starts() || now <= best * (1.0 + case.balance.tolerance) {
        return None;
    }
    let new = Decomposition::with_starts(starts.clone(), decomp.rank, decomp.periodic_y);
    slab.redistribute(world, decomp, &new);
    pc.set_decomposition(&new);
    *decomp = new;
    Some(Resplit {
        imbalance: (now, best),
        starts,
    })
}
