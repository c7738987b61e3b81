//! Step 1 of the forcing: interpolation of the window fields at the markers,
//! U(X_b) = Σ_x u(x) D(x − X_b) h² (paper Eq. 14 kernel, lattice units), each value summed
//! in the stencil's fixed order.

use super::stencil::{map_over, with_entries, Entry, StencilPlan, NONE, PREFETCH_AHEAD};
use crate::ibm::IbmError;

impl<const W: usize> Entry<W> {
    /// Σ over the stencil of w · g(cell) with window rows (`wrows`), rows outer, columns
    /// inner (a fixed order).
    #[inline(always)]
    pub(super) fn gather(&self, nx: usize, mut g: impl FnMut(usize) -> [f64; 2]) -> [f64; 2] {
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

    /// Σ over the stencil of w·ρ, w·u_x, w·u_y and (if `ARC`) w·a, in one traversal,
    /// rows outer, columns inner: each sum is the same bits as its own [`Entry::gather`].
    #[inline(always)]
    fn gather_first<const ARC: bool>(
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

/// The fused first gather over the stencils `v` (see [`StencilPlan::gather_first`]).
fn gather_first_all<const W: usize, const ARC: bool>(
    v: &[Entry<W>],
    par: bool,
    nx: usize,
    f: (&[f64], &[f64], &[f64], &[f64]),
    out: &mut [[f64; 4]],
) {
    if par {
        map_over(v, true, out, |e| e.gather_first::<ARC>(nx, f));
        return;
    }
    // One thread: the same sums, with the cells of the stencils ahead prefetched.
    let (rho, ux, uy, arc) = f;
    let fields: &[&[f64]] = if ARC {
        &[rho, ux, uy, arc]
    } else {
        &[rho, ux, uy]
    };
    for (k, (o, e)) in out.iter_mut().zip(v).enumerate() {
        if let Some(ahead) = v.get(k + PREFETCH_AHEAD) {
            ahead.prefetch_window(nx, fields);
        }
        *o = e.gather_first::<ARC>(nx, f);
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
        let (nx, par) = (self.nx(), self.parallel());
        let f = (rho, ux, uy, arc.unwrap_or(&[]));
        with_entries!(&self.entries, |v| match arc.is_some() {
            false => gather_first_all::<_, false>(v, par, nx, f, out),
            true => gather_first_all::<_, true>(v, par, nx, f, out),
        });
        Ok(())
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
        let (nx, par) = (self.nx(), self.parallel());
        with_entries!(&self.entries, |v| map_over(v, par, out, |e| e
            .gather(nx, |c| [ux[c], uy[c]])));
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
        let (nx, par) = (self.nx(), self.parallel());
        with_entries!(&self.entries, |v| map_over(v, par, out, |e| e
            .gather(nx, |c| [ux[c] + dux[c], uy[c] + duy[c]])));
        Ok(())
    }

    /// The density at every active marker, ρ_b = Σ_x ρ(x) D(x − X_b) / Σ_x D(x − X_b) over
    /// the cells inside the lattice (normalised, so a wall does not lower it), or the
    /// reference density 1 for a marker with no fluid cell.
    pub fn interpolate_density(&self, rho: &[f64], out: &mut [f64]) -> Result<(), IbmError> {
        self.check_window("window rho", rho)?;
        self.check_out("density output", out)?;
        let (nx, par) = (self.nx(), self.parallel());
        with_entries!(&self.entries, |v| map_over(v, par, out, |e| e
            .gather(nx, |c| [rho[c], 0.0])[0]));
        for (o, &sw) in out.iter_mut().zip(&self.support) {
            *o = if sw > 0.0 { *o / sw } else { 1.0 };
        }
        Ok(())
    }
}
