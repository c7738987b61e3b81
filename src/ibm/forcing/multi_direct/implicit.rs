//! The marker forces solved implicitly: no slip at every marker as one linear system,
//! solved by conjugate gradients on the markers (`ibm.solver = "implicit"`).
//!
//! # The system (lattice units, h = Δt = 1)
//! A marker force density F_b spread with arc length s_b changes the velocity the collision
//! sees by Δu(x) = f(x)/(2ρ(x)), f(x) = Σ_b F_b s_b D(x − X_b) (Guo's half force), so the
//! velocity at marker b changes by Σ_b' A_bb' q_b' with q_b' = F_b' s_b' / 2 and
//!
//!   A_bb' = Σ_x D(x − X_b) D(x − X_b') / ρ(x),
//!
//! symmetric and positive semi-definite (A = Dᵀ R⁻¹ D with D the kernel matrix and R the
//! diagonal of ρ). No slip after the forcing is A q = S, S_b = U_b − u*(X_b), one system for
//! each velocity component (Pinelli, Naqavi, Piomelli & Favier 2010, J. Comput. Phys. 229,
//! 9073, Eq. 20; Le, Khoo & Peraire 2006, J. Comput. Phys. 220, 109, solve the same system
//! of the markers). Multi-direct forcing is the Richardson iteration on it,
//! q ← q + ρ_b s_b (S − A q) (with the gain limit), which converges slowly where markers
//! are closer than the kernel resolves (eigenvalues of A near 0).
//!
//! # The solve
//! Conjugate gradients (Hestenes & Stiefel 1952) on each component from q = 0: the
//! product A p is one spreading of p, the correction Δu = f/(2ρ), one halo exchange and
//! one interpolation — the work of one multi-direct pass. S lies in the range of A
//! (S = −D u* + U, and U = 0 or a rigid motion the grid resolves), so CG reduces the
//! residual there; it stops when the largest residual |S_b − (A q)_b| over all markers and
//! ranks is below the tolerance, or at the cap. The dot products are sums over every
//! marker once, taken by the caller in (particle id, marker index) order so that they,
//! and every iterate, are the same bits on any number of ranks and threads.
//! Hand-written: the matrix exists only as the spread–interpolate pair of the stencil plan
//! (a matrix-free CG of a few dozen lines), which no sparse-solver crate takes.

use super::MultiDirectForcing;
use crate::ibm::forcing::ForcingReport;
use crate::ibm::IbmError;
use crate::ibm::WindowFields;

/// The home markers' (particle id, marker index) and per-marker values the caller sums,
/// component by component, over all markers of all ranks in key order (see
/// [`MultiDirectForcing::run_implicit`]).
pub type MarkerValues<'a> = (&'a [(u64, u32)], &'a [[f64; 2]]);

impl MultiDirectForcing {
    /// Solve the marker forces implicitly (see the module doc of
    /// `ibm::forcing::multi_direct::implicit`): conjugate gradients on A q = S until the
    /// largest marker residual is below `tol` (lattice velocity) or after `max_iter`
    /// products, then the force field and the marker forces F_b = 2 q_b / s_b. Call after
    /// [`begin`](Self::begin) instead of [`run`](Self::run). `exchange` fills the halo rows
    /// of the correction as for `run`; `max_over_ranks` returns the max over all ranks;
    /// `sum_over_markers` returns, per component, the sum of the values of every home
    /// marker of every rank in (particle id, marker index) order (on one rank: the sum in
    /// the order given, which is that order). `report.slip` holds the residual before each
    /// product and after the last; `report.iterations` the products.
    pub fn run_implicit<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        max_iter: usize,
        tol: f64,
        mut exchange: impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
        mut max_over_ranks: impl FnMut(f64) -> f64,
        mut sum_over_markers: impl FnMut(MarkerValues<'_>) -> [f64; 2],
    ) -> Result<ForcingReport, E> {
        let slab = self.require_begun()?;
        let nx = slab.grid.nx;
        fields.check(slab.window.ny * nx)?;
        // S: the slip against u* (also gathers ρ_b), the starting residual.
        self.take_slips(fields, false)?;
        let n = self.plan.len();
        let home: Vec<usize> = (0..n).filter(|&k| self.plan.is_home(k)).collect();
        let keys: Vec<(u64, u32)> = home.iter().map(|&k| self.ids[k]).collect();
        let mut r = self.slip.clone();
        let mut p = r.clone();
        let mut q = vec![[0.0f64; 2]; n];
        let mut ap = vec![[0.0f64; 2]; n];
        let mut vals = vec![[0.0f64; 2]; home.len()];
        let mut dot = |a: &[[f64; 2]], b: &[[f64; 2]], vals: &mut Vec<[f64; 2]>| {
            for (v, &k) in vals.iter_mut().zip(&home) {
                *v = [a[k][0] * b[k][0], a[k][1] * b[k][1]];
            }
            sum_over_markers((&keys, vals))
        };
        let max_res = |r: &[[f64; 2]]| r.iter().fold(0.0f64, |m, v| m.max(v[0].hypot(v[1])));
        let mut report = ForcingReport::default();
        let mut rr = dot(&r, &r, &mut vals);
        let mut iterations = 0;
        loop {
            let s = max_over_ranks(max_res(&r));
            report.slip.push(s);
            if iterations >= max_iter || s < tol {
                break;
            }
            self.apply(fields, &p, &mut ap, &mut exchange)?;
            iterations += 1;
            let pap = dot(&p, &ap, &mut vals);
            let mut stop = false;
            let mut alpha = [0.0; 2];
            for c in 0..2 {
                // pᵀAp = 0 only for p = 0 (or p in the null space of A, which S avoids):
                // that component is solved.
                alpha[c] = if pap[c] > 0.0 { rr[c] / pap[c] } else { 0.0 };
            }
            for k in 0..n {
                for c in 0..2 {
                    q[k][c] += alpha[c] * p[k][c];
                    r[k][c] -= alpha[c] * ap[k][c];
                }
            }
            let rr_new = dot(&r, &r, &mut vals);
            for c in 0..2 {
                let beta = if rr[c] > 0.0 { rr_new[c] / rr[c] } else { 0.0 };
                for pk in p.iter_mut().zip(&r) {
                    pk.0[c] = pk.1[c] + beta * pk.0[c];
                }
            }
            if rr_new == [0.0; 2] {
                stop = true;
            }
            rr = rr_new;
            if stop {
                report.slip.push(0.0);
                break;
            }
        }
        // The forces: F_b = 2 q_b / s_b, spread once into the (zeroed) force field.
        for (k, (f, qk)) in self.force.iter_mut().zip(&q).enumerate() {
            let ds = self.plan.arc_length(k);
            *f = if ds > 0.0 && self.plan.support_weight(k) > 0.0 {
                [2.0 * qk[0] / ds, 2.0 * qk[1] / ds]
            } else {
                [0.0; 2]
            };
        }
        self.clear_force_cells();
        self.plan.spread(&self.force, &mut self.fx, &mut self.fy)?;
        self.slip.copy_from_slice(&r);
        self.iterations = iterations;
        self.measured = false;
        report.iterations = iterations;
        Ok(report)
    }

    /// Zero the force field at the cells the plan spreads to (all others are zero).
    fn clear_force_cells(&mut self) {
        let (fx, fy) = (&mut self.fx, &mut self.fy);
        self.plan.for_entry_cells(|c| {
            fx[c] = 0.0;
            fy[c] = 0.0;
        });
    }

    /// out = A v (per component): v spread as q (force density 2 v_b / s_b), the
    /// correction Δu = f/(2ρ) on the own rows and their images, the halo exchange, and
    /// Δu interpolated at the markers.
    fn apply<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        v: &[[f64; 2]],
        out: &mut [[f64; 2]],
        exchange: &mut impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        let slab = self.require_begun()?;
        let nx = slab.grid.nx;
        for (k, (f, x)) in self.step_force.iter_mut().zip(v).enumerate() {
            let ds = self.plan.arc_length(k);
            *f = if ds > 0.0 {
                [2.0 * x[0] / ds, 2.0 * x[1] / ds]
            } else {
                [0.0; 2]
            };
        }
        self.clear_force_cells();
        self.plan
            .spread(&self.step_force, &mut self.fx, &mut self.fy)?;
        self.correction_from_force(fields, slab.own_in_window().start * nx, nx);
        self.correction_dirty = true;
        exchange(&mut self.dux, &mut self.duy)?;
        self.plan.interpolate(&self.dux, &self.duy, out)?;
        for (k, o) in out.iter_mut().enumerate() {
            if self.plan.support_weight(k) <= 0.0 {
                *o = [0.0; 2];
            }
        }
        Ok(())
    }
}
