//! Step 1 of the forcing: interpolation of the window fields at the markers,
//! U(X_b) = Σ_x u(x) D(x − X_b) h² (paper Eq. 14 kernel, lattice units), each value summed
//! in the stencil's fixed order.

use super::stencil::{Entry, StencilPlan, NONE, PREFETCH_AHEAD};
use crate::ibm::kernel::MAX_SUPPORT;
use crate::ibm::IbmError;

impl Entry {
    /// Σ over the stencil of w · g(cell) with window rows (`wrows`), rows outer, columns
    /// inner (a fixed order).
    #[inline(always)]
    fn gather_w<const W: usize>(
        &self,
        nx: usize,
        mut g: impl FnMut(usize) -> [f64; 2],
    ) -> [f64; 2] {
        let mut s = [0.0; 2];
        for k in 0..W {
            if self.wrows[k] == NONE {
                continue;
            }
            let base = self.wrows[k] as usize * nx;
            for a in 0..W {
                if self.cols[a] == NONE {
                    continue;
                }
                let wt = self.wy[k] * self.wx[a];
                let v = g(base + self.cols[a] as usize);
                s[0] += wt * v[0];
                s[1] += wt * v[1];
            }
        }
        s
    }
}

impl Entry {
    /// Σ over the stencil of w·ρ, w·u_x, w·u_y and (if `ARC`) w·a, in one traversal,
    /// rows outer, columns inner: each sum is the same bits as its own [`Entry::gather_w`].
    #[inline(always)]
    fn gather_first_w<const W: usize, const ARC: bool>(
        &self,
        nx: usize,
        (rho, ux, uy, arc): (&[f64], &[f64], &[f64], &[f64]),
    ) -> [f64; 4] {
        let mut s = [0.0; 4];
        for k in 0..W {
            if self.wrows[k] == NONE {
                continue;
            }
            let base = self.wrows[k] as usize * nx;
            for a in 0..W {
                if self.cols[a] == NONE {
                    continue;
                }
                let wt = self.wy[k] * self.wx[a];
                let c = base + self.cols[a] as usize;
                s[0] += wt * rho[c];
                s[1] += wt * ux[c];
                s[2] += wt * uy[c];
                if ARC {
                    s[3] += wt * arc[c];
                }
            }
        }
        s
    }
}

impl StencilPlan {
    /// The first gather of an IBM step, fused: per active marker Σ_x ρ D, Σ_x u* D (both
    /// components) and, with `arc`, Σ_x a D (the spread arc lengths of the gain limit),
    /// in one pass over the stencils instead of three (the passes re-read every stencil
    /// and its cells from memory); `out[k]` = those four sums (the last 0 without `arc`),
    /// each the same bits as [`interpolate_density`](Self::interpolate_density)'s,
    /// [`interpolate`](Self::interpolate)'s and the gain's separate gathers.
    pub(super) fn gather_first(
        &self,
        (rho, ux, uy): (&[f64], &[f64], &[f64]),
        arc: Option<&[f64]>,
        out: &mut [[f64; 4]],
    ) -> Result<(), IbmError> {
        self.check_window("window rho", rho)?;
        self.check_window("interpolated ux", ux)?;
        self.check_window("interpolated uy", uy)?;
        if let Some(a) = arc {
            self.check_window("spread arc lengths", a)?;
        }
        self.check_out("first gather output", out)?;
        let nx = self.nx();
        let f = (rho, ux, uy, arc.unwrap_or(&[]));
        if !self.parallel() {
            // One thread: the same sums, with the cells of the stencils ahead prefetched.
            let w = self.kernel.support();
            let fields: &[&[f64]] = match arc {
                Some(a) => &[rho, ux, uy, a],
                None => &[rho, ux, uy],
            };
            for (k, o) in out.iter_mut().enumerate() {
                if let Some(e) = self.entries.get(k + PREFETCH_AHEAD) {
                    e.prefetch_window(w, nx, fields);
                }
                let e = &self.entries[k];
                *o = match (w, arc.is_some()) {
                    (2, false) => e.gather_first_w::<2, false>(nx, f),
                    (2, true) => e.gather_first_w::<2, true>(nx, f),
                    (3, false) => e.gather_first_w::<3, false>(nx, f),
                    (3, true) => e.gather_first_w::<3, true>(nx, f),
                    (_, false) => e.gather_first_w::<MAX_SUPPORT, false>(nx, f),
                    (_, true) => e.gather_first_w::<MAX_SUPPORT, true>(nx, f),
                };
            }
            return Ok(());
        }
        match (self.kernel.support(), arc.is_some()) {
            (2, false) => self.map_entries(out, |e| e.gather_first_w::<2, false>(nx, f)),
            (2, true) => self.map_entries(out, |e| e.gather_first_w::<2, true>(nx, f)),
            (3, false) => self.map_entries(out, |e| e.gather_first_w::<3, false>(nx, f)),
            (3, true) => self.map_entries(out, |e| e.gather_first_w::<3, true>(nx, f)),
            (_, false) => self.map_entries(out, |e| e.gather_first_w::<MAX_SUPPORT, false>(nx, f)),
            (_, true) => self.map_entries(out, |e| e.gather_first_w::<MAX_SUPPORT, true>(nx, f)),
        }
        Ok(())
    }

    /// Σ over the stencil of w · g(cell), rows outer, columns inner (a fixed order).
    #[inline]
    pub(super) fn gather(&self, e: &Entry, g: impl FnMut(usize) -> [f64; 2]) -> [f64; 2] {
        let nx = self.nx();
        match self.kernel.support() {
            2 => e.gather_w::<2>(nx, g),
            3 => e.gather_w::<3>(nx, g),
            _ => e.gather_w::<MAX_SUPPORT>(nx, g),
        }
    }

    /// Interpolate a vector field given on the window (row-major `window.ny × nx`) at every
    /// active marker: U(X_b) = Σ_x u(x) D(x − X_b) h² (paper Eq. 14 kernel, lattice units).
    /// Stencil points beyond a wall count as zero. Parallel over markers; each value is
    /// summed in the stencil's fixed order.
    pub fn interpolate(
        &self,
        ux: &[f64],
        uy: &[f64],
        out: &mut [[f64; 2]],
    ) -> Result<(), IbmError> {
        self.check_window("interpolated ux", ux)?;
        self.check_window("interpolated uy", uy)?;
        self.check_out("interpolation output", out)?;
        self.map_entries(out, |e| self.gather(e, |c| [ux[c], uy[c]]));
        Ok(())
    }

    /// Interpolate the sum of two window fields, (ux + dux, uy + duy), summed per cell
    /// before weighting: the corrected velocity u* + Δu of multi-direct forcing.
    pub fn interpolate_sum(
        &self,
        ux: &[f64],
        uy: &[f64],
        dux: &[f64],
        duy: &[f64],
        out: &mut [[f64; 2]],
    ) -> Result<(), IbmError> {
        self.check_window("interpolated ux", ux)?;
        self.check_window("interpolated uy", uy)?;
        self.check_window("correction dux", dux)?;
        self.check_window("correction duy", duy)?;
        self.check_out("interpolation output", out)?;
        self.map_entries(out, |e| {
            self.gather(e, |c| [ux[c] + dux[c], uy[c] + duy[c]])
        });
        Ok(())
    }

    /// The density at every active marker, ρ_b = Σ_x ρ(x) D(x − X_b) / Σ_x D(x − X_b) over
    /// the cells inside the lattice (normalised, so a wall does not lower it), or the
    /// reference density 1 for a marker with no fluid cell.
    pub fn interpolate_density(&self, rho: &[f64], out: &mut [f64]) -> Result<(), IbmError> {
        self.check_window("window rho", rho)?;
        self.check_out("density output", out)?;
        self.map_entries(out, |e| self.gather(e, |c| [rho[c], 0.0])[0]);
        for (o, &sw) in out.iter_mut().zip(&self.support) {
            *o = if sw > 0.0 { *o / sw } else { 1.0 };
        }
        Ok(())
    }
}
