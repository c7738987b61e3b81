//! Step 3 of the forcing: spreading of the marker forces to the own rows of the lattice,
//! f(x) += Σ_b F_b D(x − X_b) s_b h (paper Eqs. 15–16), each cell adding its markers'
//! terms in marker order.

use rayon::prelude::*;

use super::stencil::{with_entries, StencilPlan, NONE, PREFETCH_AHEAD};
use crate::ibm::IbmError;

impl StencilPlan {
    /// Spread marker forces into the own rows: f(x) += Σ_b F_b D(x − X_b) s_b h (paper
    /// Eqs. 15–16, lattice units: `forces` are force densities F_b per active marker,
    /// `fx`, `fy` the per-cell force density, row-major `own.ny × nx`).
    ///
    /// Only cells of own rows are written; a stencil crossing a slab face deposits its
    /// other part on the neighbouring rank, which holds the same marker and computes the
    /// same F_b, so nothing is lost or counted twice. Each cell adds its markers' terms in
    /// marker order (parallel over rows, no atomics), hence bit-identical for any split.
    pub fn spread(
        &self,
        forces: &[[f64; 2]],
        fx: &mut [f64],
        fy: &mut [f64],
    ) -> Result<(), IbmError> {
        self.check_out("spread forces", forces)?;
        let n = self.own_len();
        for (what, s) in [("force field fx", &*fx), ("force field fy", &*fy)] {
            if s.len() != n {
                return Err(IbmError::Length {
                    what,
                    got: s.len(),
                    expected: n,
                });
            }
        }
        let nx = self.nx();
        if nx == 0 {
            return Ok(());
        }
        if !self.parallel() {
            // Entry by entry: each cell still adds its markers' terms in marker order, and
            // each term is the same product as in the row-parallel loop below (same bits).
            with_entries!(&self.entries, |v| {
                for (i, (e, f)) in v.iter().zip(forces).enumerate() {
                    if let Some(ahead) = v.get(i + PREFETCH_AHEAD) {
                        ahead.prefetch_own(nx, fx, fy);
                    }
                    let c = [f[0] * e.ds, f[1] * e.ds];
                    e.for_own_cells(nx, |cell, k, a| {
                        let wt = e.wy[k] * e.wx[a];
                        fx[cell] += c[0] * wt;
                        fy[cell] += c[1] * wt;
                    });
                }
            });
            return Ok(());
        }
        with_entries!(&self.entries, |v| {
            fx.par_chunks_mut(nx)
                .zip(fy.par_chunks_mut(nx))
                .enumerate()
                .for_each(|(r, (rx, ry))| {
                    let items =
                        &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
                    for &(i, k) in items {
                        let e = &v[i as usize];
                        let f = forces[i as usize];
                        let c = [f[0] * e.ds, f[1] * e.ds];
                        let wy = e.wy[k as usize];
                        for a in 0..e.cols.len() {
                            if e.cols[a] == NONE {
                                continue;
                            }
                            let wt = wy * e.wx[a];
                            let col = e.cols[a] as usize;
                            rx[col] += c[0] * wt;
                            ry[col] += c[1] * wt;
                        }
                    }
                })
        });
        Ok(())
    }

    /// Spread every active marker's s_b h with its kernel weights into `out` (own rows,
    /// row-major `own.ny × nx`): out(x) += Σ_b s_b h D(x − X_b), each cell adding its
    /// markers in marker order, the x component of [`StencilPlan::spread`] of unit forces
    /// (same bits).
    pub(super) fn spread_arc(&self, out: &mut [f64]) {
        let nx = self.nx();
        if nx == 0 {
            return;
        }
        if self.parallel() {
            with_entries!(&self.entries, |v| {
                out.par_chunks_mut(nx).enumerate().for_each(|(r, row)| {
                    let items =
                        &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
                    for &(i, k) in items {
                        let e = &v[i as usize];
                        let (c, wy) = (1.0 * e.ds, e.wy[k as usize]);
                        for a in (0..e.cols.len()).filter(|&a| e.cols[a] != NONE) {
                            row[e.cols[a] as usize] += c * (wy * e.wx[a]);
                        }
                    }
                })
            });
        } else {
            with_entries!(&self.entries, |v| {
                for e in v {
                    let c = 1.0 * e.ds;
                    e.for_own_cells(nx, |cell, k, a| out[cell] += c * (e.wy[k] * e.wx[a]));
                }
            });
        }
    }
}
