//! Everything that talks to MPI: the slab decomposition of the lattice along y, the halo
//! exchange of the populations that cross a slab face, and reductions. Physics modules
//! never see a communicator; they get a local slab and call nothing here.

pub mod decomposition;
pub mod halo;
pub mod particles;
pub mod rows;

pub use decomposition::{balanced_starts, imbalance, split_rows, Decomposition};
pub use halo::HaloExchange;
pub use rows::{
    all_gather_rows, exchange_between, exchange_window_rows, exchange_with, redistribute_rows,
};

use mpi::collective::SystemOperation;
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;

/// Displacements (exclusive prefix sums) of per-rank element counts, for the variable
/// collectives.
pub(crate) fn displacements(counts: &[i32]) -> Vec<i32> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

/// Sum of one f64 over all ranks (rank order fixed by MPI's reduction tree on equal
/// communicators; use only for diagnostics, never for state that must be bit-identical
/// across rank counts).
pub fn sum_f64(comm: &SimpleCommunicator, v: f64) -> f64 {
    let mut out = 0.0;
    comm.all_reduce_into(&v, &mut out, SystemOperation::sum());
    out
}

/// Maximum of one f64 over all ranks (exact: max is order-independent).
pub fn max_f64(comm: &SimpleCommunicator, v: f64) -> f64 {
    let mut out = 0.0;
    comm.all_reduce_into(&v, &mut out, SystemOperation::max());
    out
}

/// Element-wise maximum of a few f64 over all ranks, in place (one reduction).
pub fn max_f64s(comm: &SimpleCommunicator, v: &mut [f64]) {
    let send = v.to_vec();
    comm.all_reduce_into(&send[..], v, SystemOperation::max());
}

/// Gather every rank's rows (row-major, `local.len()` = own rows × row length) to rank 0
/// in global row order; `None` on the other ranks. Collective.
pub fn gather_rows_to_root(comm: &SimpleCommunicator, local: &[f64]) -> Option<Vec<f64>> {
    let size = comm.size() as usize;
    let n = local.len() as i32;
    let root = comm.process_at_rank(0);
    if comm.rank() == 0 {
        let mut counts = vec![0i32; size];
        root.gather_into_root(&n, &mut counts[..]);
        let displs = displacements(&counts);
        let mut all = vec![0.0f64; counts.iter().sum::<i32>() as usize];
        {
            let mut part = mpi::datatype::PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
            root.gather_varcount_into_root(local, &mut part);
        }
        Some(all)
    } else {
        root.gather_into(&n);
        root.gather_varcount_into(local);
        None
    }
}

/// Logical OR over all ranks.
pub fn any(comm: &SimpleCommunicator, v: bool) -> bool {
    let x = v as i32;
    let mut out = 0i32;
    comm.all_reduce_into(&x, &mut out, SystemOperation::max());
    out != 0
}

/// Concatenate every rank's `local` slice in rank order, on every rank (collective).
pub fn all_gather_f64(comm: &SimpleCommunicator, local: &[f64]) -> Vec<f64> {
    let size = comm.size() as usize;
    let n = local.len() as i32;
    let mut counts = vec![0i32; size];
    comm.all_gather_into(&n, &mut counts[..]);
    let displs = displacements(&counts);
    let mut all = vec![0.0f64; counts.iter().sum::<i32>() as usize];
    {
        let mut part = mpi::datatype::PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
        comm.all_gather_varcount_into(local, &mut part);
    }
    all
}

/// Per component, the sum over the markers of all ranks of `values` (one pair per marker
/// key (particle id, marker index); every key on exactly one rank), formed in key order on
/// every rank: the same bits for any decomposition (the dot products of the implicit IBM
/// solve, `ibm::MultiDirectForcing::run_implicit`). Collective.
pub fn marker_sum(comm: &SimpleCommunicator, keys: &[(u64, u32)], values: &[[f64; 2]]) -> [f64; 2] {
    let mut local = Vec::with_capacity(4 * keys.len());
    for (k, v) in keys.iter().zip(values) {
        local.extend_from_slice(&[k.0 as f64, k.1 as f64, v[0], v[1]]);
    }
    let all = if comm.size() == 1 {
        local
    } else {
        all_gather_f64(comm, &local)
    };
    let mut rows: Vec<&[f64]> = all.chunks_exact(4).collect();
    let key = |r: &[f64]| (r[0] as u64, r[1] as u64);
    if !rows.windows(2).all(|w| key(w[0]) <= key(w[1])) {
        rows.sort_by_key(|r| key(r));
    }
    rows.iter()
        .fold([0.0; 2], |s, r| [s[0] + r[2], s[1] + r[3]])
}

/// Sum of per-rank values computed in a rank-count-independent way: every rank sends its
/// per-row partial sums to all, and the sum runs over global rows in order. Bit-identical
/// for any decomposition (used for the mass drift reported in `summary.json`).
pub fn ordered_row_sum(comm: &SimpleCommunicator, local_rows: &[f64]) -> f64 {
    all_gather_f64(comm, local_rows).iter().sum()
}
