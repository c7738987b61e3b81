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

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::grid::Slab;
use super::kernel::{DeltaKernel, MAX_SUPPORT};
use super::markers::MarkerSet;
use super::IbmError;

const NONE: u32 = u32::MAX;

/// The fluid fields on a rank's window of rows (own rows plus halo, see [`Slab`]),
/// row-major `window.ny × nx`, lattice units: the pre-IBM velocity u* and the density ρ.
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
    fn check(&self, n: usize) -> Result<(), IbmError> {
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

/// One marker's stencil, resolved against a slab.
#[derive(Clone, Copy, Debug)]
struct Entry {
    /// Index of the marker in the set.
    marker: u32,
    /// Whether this rank reports the marker's force (its home row is an own row).
    home: bool,
    /// s_b h (lattice units).
    ds: f64,
    /// Σ of the weights of the stencil points inside the lattice (1 away from walls).
    support_weight: f64,
    /// Global column of each stencil column, NONE beyond a wall.
    cols: [u32; MAX_SUPPORT],
    /// Window row of each stencil row, NONE beyond a wall.
    wrows: [u32; MAX_SUPPORT],
    /// Own row (index among the own rows) of each stencil row, NONE if not own.
    orows: [u32; MAX_SUPPORT],
    /// δ weights along x and y.
    wx: [f64; MAX_SUPPORT],
    wy: [f64; MAX_SUPPORT],
}

impl Entry {
    /// No marker, no cells.
    const UNUSED: Entry = Entry {
        marker: 0,
        home: false,
        ds: 0.0,
        support_weight: 0.0,
        cols: [NONE; MAX_SUPPORT],
        wrows: [NONE; MAX_SUPPORT],
        orows: [NONE; MAX_SUPPORT],
        wx: [0.0; MAX_SUPPORT],
        wy: [0.0; MAX_SUPPORT],
    };
}

/// Stencil bookkeeping of a marker set on one slab: which markers this rank handles
/// (**active**: the stencil touches an own row, or the marker's home row is an own row),
/// their kernel weights and cell indices, and (for the row-parallel loops of large sets)
/// for each own row the list of markers whose stencil covers it, in marker order. Build
/// once per IBM step (the markers do not move during it) and use for every interpolation
/// and spreading of that step.
#[derive(Clone, Debug, Default)]
pub struct StencilPlan {
    slab: Option<Slab>,
    kernel: DeltaKernel,
    entries: Vec<Entry>,
    /// CSR over own rows: items `row_start[r]..row_start[r + 1]` of `row_items`.
    row_start: Vec<u32>,
    /// (entry, stencil row k) pairs, in entry (= marker) order within each own row.
    row_items: Vec<(u32, u8)>,
    n_markers: usize,
    resolved: Vec<Result<Option<Entry>, IbmError>>,
    /// Scratch of `rebuild`: the next free item of each own row.
    fill: Vec<u32>,
    /// Whether the per-marker loops of this plan run in parallel (decided at `rebuild`;
    /// the own-row lists exist only then).
    par: bool,
}

/// Below this many markers (or with one thread) the per-marker loops of a step run on the
/// calling thread: handing a few thousand markers of a few ns each to other threads costs
/// more than it saves (and the results are the same bits either way).
const PAR_MIN_MARKERS: usize = 8192;

/// Whether a per-marker loop over `n` markers should run in parallel.
fn worth_parallel(n: usize) -> bool {
    rayon::current_num_threads() > 1 && n >= PAR_MIN_MARKERS
}

impl Entry {
    /// Call `f(cell, k, a)` for the own-row cells of this stencil (cell = `r * nx +
    /// column` among the own rows; stencil row k, column a), rows outer, columns inner.
    #[inline]
    fn for_own_cells(&self, w: usize, nx: usize, f: impl FnMut(usize, usize, usize)) {
        // With the support a constant the loops unroll: the stencil loops of a step
        // spent much of their time on loop control for 2 × 2 stencils.
        match w {
            2 => self.for_own_cells_w::<2>(nx, f),
            3 => self.for_own_cells_w::<3>(nx, f),
            _ => self.for_own_cells_w::<MAX_SUPPORT>(nx, f),
        }
    }

    #[inline(always)]
    fn for_own_cells_w<const W: usize>(&self, nx: usize, mut f: impl FnMut(usize, usize, usize)) {
        for k in 0..W {
            if self.orows[k] == NONE {
                continue;
            }
            let o = self.orows[k] as usize * nx;
            for a in 0..W {
                if self.cols[a] != NONE {
                    f(o + self.cols[a] as usize, k, a);
                }
            }
        }
    }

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

/// The stencil of marker `b` on `slab`, or `None` if the marker is not active there.
fn resolve(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
) -> Result<Option<Entry>, IbmError> {
    let mut e = Entry::UNUSED;
    Ok(resolve_into(slab, kernel, markers, b, &mut e)?.then_some(e))
}

/// [`resolve`] into `e` (whether the marker is active): the serial loop resolves straight
/// into the plan's entry list, without moving each entry through a `Result<Option<_>>`
/// (the profile had put most of the stencils' time on those copies).
fn resolve_into(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
    e: &mut Entry,
) -> Result<bool, IbmError> {
    match kernel.support() {
        2 => resolve_into_w::<2>(slab, kernel, markers, b, e),
        3 => resolve_into_w::<3>(slab, kernel, markers, b, e),
        _ => resolve_into_w::<MAX_SUPPORT>(slab, kernel, markers, b, e),
    }
}

/// [`resolve_into`] for a kernel of support `W` (loops with constant bounds unroll).
#[inline(always)]
fn resolve_into_w<const W: usize>(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
    e: &mut Entry,
) -> Result<bool, IbmError> {
    let (w, grid) = (W, slab.grid);
    let p = markers.positions()[b];
    let sy = kernel.stencil(p[1]);
    let home = slab.own_row(markers.home_row(b, &grid)).is_some();
    let touches = (0..w).any(|k| {
        grid.wrap_row(sy.start + k as isize)
            .is_some_and(|g| slab.own_row(g).is_some())
    });
    if !(home || touches) {
        return Ok(false);
    }
    let sx = kernel.stencil(p[0]);
    *e = Entry {
        marker: b as u32,
        home,
        ds: markers.arc_lengths()[b],
        wx: sx.weights,
        wy: sy.weights,
        ..Entry::UNUSED
    };
    for k in 0..w {
        if let Some(c) = grid.wrap_col(sx.start + k as isize) {
            e.cols[k] = c as u32;
        }
        if let Some(g) = grid.wrap_row(sy.start + k as isize) {
            if let Some(r) = slab.own_row(g) {
                e.orows[k] = r as u32;
            }
            match slab.window_row(g) {
                Some(r) => e.wrows[k] = r as u32,
                None => {
                    return Err(IbmError::WindowTooSmall {
                        marker: b,
                        particle: markers.particles()[markers.particle_of()[b] as usize].id,
                        row: g,
                        window_y0: slab.window.y0,
                        window_end: slab.window.end(),
                        halo: kernel.halo_rows(),
                    });
                }
            }
        }
    }
    let mut sw = 0.0;
    for k in (0..w).filter(|&k| e.wrows[k] != NONE) {
        for a in (0..w).filter(|&a| e.cols[a] != NONE) {
            sw += e.wy[k] * e.wx[a];
        }
    }
    e.support_weight = sw;
    Ok(true)
}

impl StencilPlan {
    /// Resolve the stencils of `markers` with `kernel` against `slab`.
    ///
    /// Errors with [`IbmError::WindowTooSmall`] if an active marker needs a row outside the
    /// window: the halo must be at least `kernel.halo_rows()` = support − 1 rows on each
    /// side of the own rows (then it never fails for markers in the lattice).
    pub fn new(slab: Slab, kernel: DeltaKernel, markers: &MarkerSet) -> Result<Self, IbmError> {
        let mut plan = StencilPlan::default();
        plan.rebuild(slab, kernel, markers)?;
        Ok(plan)
    }

    /// As [`StencilPlan::new`], reusing this plan's allocations.
    pub fn rebuild(
        &mut self,
        slab: Slab,
        kernel: DeltaKernel,
        markers: &MarkerSet,
    ) -> Result<(), IbmError> {
        let w = kernel.support();
        slab.check(w)?;
        self.slab = Some(slab);
        self.kernel = kernel;
        self.entries.clear();
        self.row_start.clear();
        self.row_items.clear();
        self.par = false;
        self.n_markers = markers.len();
        if !worth_parallel(markers.len()) {
            // Small sets: a parallel resolve costs more in hand-overs than it saves.
            for b in 0..markers.len() {
                self.entries.push(Entry::UNUSED);
                let e = self.entries.last_mut().expect("just pushed");
                if !resolve_into(&slab, kernel, markers, b, e)? {
                    self.entries.pop();
                }
            }
        } else {
            // Resolve every marker in parallel (weights need square roots), keep the active
            // ones in marker order; the first error in marker order wins.
            self.resolved.clear();
            self.resolved.par_extend(
                (0..markers.len())
                    .into_par_iter()
                    .with_min_len(512)
                    .map(|b| resolve(&slab, kernel, markers, b)),
            );
            for r in self.resolved.drain(..) {
                if let Some(e) = r? {
                    self.entries.push(e);
                }
            }
        }
        // Own-row lists, filled in entry order so each cell sees its markers in marker order;
        // only the row-parallel loops read them.
        self.par = worth_parallel(self.entries.len());
        if !self.par {
            return Ok(());
        }
        let own = slab.own.ny;
        self.row_start.clear();
        self.row_start.resize(own + 1, 0);
        for e in &self.entries {
            for &r in e.orows[..w].iter().filter(|&&r| r != NONE) {
                self.row_start[r as usize + 1] += 1;
            }
        }
        for r in 0..own {
            self.row_start[r + 1] += self.row_start[r];
        }
        self.row_items.clear();
        self.row_items.resize(self.row_start[own] as usize, (0, 0));
        self.fill.clear();
        self.fill.extend_from_slice(&self.row_start[..own]);
        for (i, e) in self.entries.iter().enumerate() {
            for k in (0..w).filter(|&k| e.orows[k] != NONE) {
                let r = e.orows[k] as usize;
                self.row_items[self.fill[r] as usize] = (i as u32, k as u8);
                self.fill[r] += 1;
            }
        }
        Ok(())
    }

    /// The slab the plan was built for.
    pub fn slab(&self) -> Option<Slab> {
        self.slab
    }

    /// The kernel the plan was built with.
    pub fn kernel(&self) -> DeltaKernel {
        self.kernel
    }

    /// Number of active markers (the per-marker arrays of this plan have this length).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no marker is active on this rank.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Marker index (in the set) of active marker `k`; increasing in `k`.
    pub fn marker(&self, k: usize) -> usize {
        self.entries[k].marker as usize
    }

    /// Whether this rank reports the force of active marker `k` (its home row is owned).
    pub fn is_home(&self, k: usize) -> bool {
        self.entries[k].home
    }

    /// Σ of active marker `k`'s kernel weights over the cells inside the lattice: 1 to
    /// round-off away from walls, less near a wall, 0 for a marker with no fluid cell.
    pub fn support_weight(&self, k: usize) -> f64 {
        self.entries[k].support_weight
    }

    /// Call `f(column)` for every cell of own row `r` that spreading writes (a cell may
    /// come more than once).
    fn for_row_cells(&self, r: usize, mut f: impl FnMut(usize)) {
        let w = self.kernel.support();
        let items = &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
        for &(i, _) in items {
            let e = &self.entries[i as usize];
            for &c in e.cols[..w].iter().filter(|&&c| c != NONE) {
                f(c as usize);
            }
        }
    }

    /// Call `f(cell)` for every own-row cell (index `r * nx + column` among the own rows)
    /// that spreading writes, entry by entry (a cell may come more than once).
    fn for_entry_cells(&self, mut f: impl FnMut(usize)) {
        let (w, nx) = (self.kernel.support(), self.nx());
        for e in &self.entries {
            e.for_own_cells(w, nx, |c, _, _| f(c));
        }
    }

    /// `out[k] = f(entry k)` for every active marker, in parallel for large sets.
    fn map_entries<T: Send>(&self, out: &mut [T], f: impl Fn(&Entry) -> T + Sync) {
        if self.parallel() {
            out.par_iter_mut()
                .zip(self.entries.par_iter())
                .with_min_len(256)
                .for_each(|(o, e)| *o = f(e));
        } else {
            for (o, e) in out.iter_mut().zip(&self.entries) {
                *o = f(e);
            }
        }
    }

    /// Whether the per-marker loops of this plan run in parallel.
    fn parallel(&self) -> bool {
        self.par
    }

    fn nx(&self) -> usize {
        self.slab.map_or(0, |s| s.grid.nx)
    }

    fn window_len(&self) -> usize {
        self.slab.map_or(0, |s| s.window.ny * s.grid.nx)
    }

    fn own_len(&self) -> usize {
        self.slab.map_or(0, |s| s.own.ny * s.grid.nx)
    }

    fn check_window(&self, what: &'static str, s: &[f64]) -> Result<(), IbmError> {
        let expected = self.window_len();
        if s.len() != expected {
            return Err(IbmError::Length {
                what,
                got: s.len(),
                expected,
            });
        }
        Ok(())
    }

    fn check_out<T>(&self, what: &'static str, s: &[T]) -> Result<(), IbmError> {
        if s.len() != self.len() {
            return Err(IbmError::Length {
                what,
                got: s.len(),
                expected: self.len(),
            });
        }
        Ok(())
    }

    /// Σ over the stencil of w · g(cell), rows outer, columns inner (a fixed order).
    #[inline]
    fn gather(&self, e: &Entry, g: impl FnMut(usize) -> [f64; 2]) -> [f64; 2] {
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
        self.map_entries(out, |e| {
            if e.support_weight > 0.0 {
                self.gather(e, |c| [rho[c], 0.0])[0] / e.support_weight
            } else {
                1.0
            }
        });
        Ok(())
    }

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
        let (w, nx) = (self.kernel.support(), self.nx());
        if nx == 0 {
            return Ok(());
        }
        if !self.parallel() {
            // Entry by entry: each cell still adds its markers' terms in marker order, and
            // each term is the same product as in the row-parallel loop below (same bits).
            for (e, f) in self.entries.iter().zip(forces) {
                let c = [f[0] * e.ds, f[1] * e.ds];
                e.for_own_cells(w, nx, |cell, k, a| {
                    let wt = e.wy[k] * e.wx[a];
                    fx[cell] += c[0] * wt;
                    fy[cell] += c[1] * wt;
                });
            }
            return Ok(());
        }
        fx.par_chunks_mut(nx)
            .zip(fy.par_chunks_mut(nx))
            .enumerate()
            .for_each(|(r, (rx, ry))| {
                let items =
                    &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
                for &(i, k) in items {
                    let e = &self.entries[i as usize];
                    let f = forces[i as usize];
                    let c = [f[0] * e.ds, f[1] * e.ds];
                    let wy = e.wy[k as usize];
                    for a in 0..w {
                        if e.cols[a] == NONE {
                            continue;
                        }
                        let wt = wy * e.wx[a];
                        let col = e.cols[a] as usize;
                        rx[col] += c[0] * wt;
                        ry[col] += c[1] * wt;
                    }
                }
            });
        Ok(())
    }

    /// Spread every active marker's s_b h with its kernel weights into `out` (own rows,
    /// row-major `own.ny × nx`): out(x) += Σ_b s_b h D(x − X_b), each cell adding its
    /// markers in marker order, the x component of [`StencilPlan::spread`] of unit forces
    /// (same bits).
    fn spread_arc(&self, out: &mut [f64]) {
        let (w, nx) = (self.kernel.support(), self.nx());
        if nx == 0 {
            return;
        }
        if self.parallel() {
            out.par_chunks_mut(nx).enumerate().for_each(|(r, row)| {
                let items =
                    &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
                for &(i, k) in items {
                    let e = &self.entries[i as usize];
                    let (c, wy) = (1.0 * e.ds, e.wy[k as usize]);
                    for a in (0..w).filter(|&a| e.cols[a] != NONE) {
                        row[e.cols[a] as usize] += c * (wy * e.wx[a]);
                    }
                }
            });
        } else {
            for e in &self.entries {
                let c = 1.0 * e.ds;
                e.for_own_cells(w, nx, |cell, k, a| out[cell] += c * (e.wy[k] * e.wx[a]));
            }
        }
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

/// Multi-direct forcing on one rank (Wang, Fan & Luo 2008; Hayashi et al. 2012; plain
/// direct forcing, paper Eq. 17, is one iteration). Reusable across time steps.
///
/// # Protocol for the coupling loop, per LBM step (all ranks in lockstep)
/// 1. Compute u* = (Σ f c + F_body/2)/ρ and ρ on the own rows and fill every window row
///    (except rows beyond a wall, never read) with the owning rank's values: a halo of at
///    least `kernel.halo_rows()` = support − 1 rows on each side, exchanged like the
///    streaming halo (from ranks further away when slabs are thinner than that). On one
///    rank use a halo of 0: periodic stencil rows wrap onto own rows. Build the
///    [`MarkerSet`] of every particle (owned and ghost) whose markers' stencils may touch
///    the own rows (bounding box within `radius() + 1` rows of them), sorted by global id.
/// 2. [`begin`](Self::begin) with the slab, kernel, markers and window fields.
/// 3. Loop: `s = `[`measure_slip`](Self::measure_slip)`(fields)`, reduce `s` with **max**
///    over all ranks; stop if `iterations() == n_iter` or `s < tol`; else
///    [`iterate_local`](Self::iterate_local)`(fields)`, then exchange the halo rows of the
///    correction ([`correction_mut`](Self::correction_mut), window rows listed by
///    [`halo_rows`](Self::halo_rows); window rows that are images of own rows are filled
///    by `iterate_local` itself) exactly as for u*: each rank sends its own rows of Δu and
///    receives its halo rows. [`run`](Self::run) does this loop with two closures. The
///    own rows of Δu are final after `iterate_local`; only the halo is stale.
/// 4. Hand [`force_field`](Self::force_field) (own rows) to the fluid's Guo forcing.
/// 5. Send [`home_forces`](Self::home_forces) to the particles' owners, which assemble the
///    full marker force list of each particle in marker order and call
///    [`particle_loads`](crate::ibm::particle_loads), plus
///    [`internal_fluid_load`](crate::ibm::internal_fluid_load).
#[derive(Clone, Debug, Default)]
pub struct MultiDirectForcing {
    plan: StencilPlan,
    rho_b: Vec<f64>,
    desired: Vec<[f64; 2]>,
    slip: Vec<[f64; 2]>,
    step_force: Vec<[f64; 2]>,
    force: Vec<[f64; 2]>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    dux: Vec<f64>,
    duy: Vec<f64>,
    /// (window row, own row) pairs of window rows that are images of own rows.
    images: Vec<(usize, usize)>,
    /// (particle id, index within the particle) of each active marker.
    ids: Vec<(u64, u32)>,
    /// The slab of the last step (the arrays keep their shape while it does not change).
    last_slab: Option<Slab>,
    iterations: usize,
    measured: bool,
    begun: bool,
    /// Whether [`run`](Self::run) limits the forcing gain of crowded markers.
    limit_gain: bool,
    /// Whether Δu may be non-zero somewhere (else `begin` need not clear it).
    correction_dirty: bool,
    /// Whether the force field came back all zero
    /// ([`restore_zeroed_force_field`](Self::restore_zeroed_force_field)).
    force_zeroed: bool,
    /// Per active marker: 1 / max(1, g_b), g_b = Σ_b' s_b' h Σ_x D(x − X_b) D(x − X_b')
    /// (1 for every marker unless the gain limit is on).
    gain: Vec<f64>,
}

impl MultiDirectForcing {
    /// An empty forcing state; call [`begin`](Self::begin) each step.
    pub fn new() -> Self {
        Self::default()
    }

    /// Switch the gain limit of [`run`](Self::run) on or off (off by default).
    ///
    /// One direct-forcing iteration changes the interpolated velocity at marker b by
    /// Σ_b' M_bb' (U_b' − U(X_b')), with M_bb' = s_b' h Σ_x D(x − X_b) D(x − X_b') (Guo's
    /// half force f/(2ρ) of F_b' = 2ρ(U_b' − U(X_b'))). A lone marker of a particle
    /// whose markers are one stencil apart has g_b = Σ_b' M_bb' ≈ 1 (Roma3 at 4 h:
    /// 0.99), as intended. Where the stencils of two particles overlap (touching or
    /// nearly touching particles) g_b reaches 2 and more: the same fluid is corrected by
    /// both particles, the velocity overshoots the wanted one by (g_b − 1) × the slip,
    /// and as the slip of the next step is built from that overshoot the gap mode grows
    /// by a factor ≈ g_b − 1 per step (plus the particles' explicit reaction).
    ///
    /// With the limit on, each marker force is multiplied by 1 / max(1, g_b) (a Jacobi
    /// scaling by the row sums of M where they exceed 1): M then has all eigenvalues in
    /// [0, 1] (M R⁻¹ is similar to the non-negative R⁻¹ M with row sums ≤ 1 for
    /// non-negative kernels), so a forcing iteration never overshoots; markers with
    /// g_b ≤ 1 — every marker of a particle away from other particles, for the kernels and
    /// spacings of the shipped cases — keep their force bit for bit. Costs one spreading,
    /// one interpolation and one halo exchange of the correction per step.
    pub fn set_gain_limit(&mut self, on: bool) {
        self.limit_gain = on;
    }

    /// Per active marker, the factor 1 / max(1, g_b) of the last [`run`](Self::run)
    /// (1 everywhere when the gain limit is off); see [`set_gain_limit`](Self::set_gain_limit).
    pub fn gain_factors(&self) -> &[f64] {
        &self.gain
    }

    /// Compute [`gain_factors`](Self::gain_factors): spread s_b' h D into the own rows of
    /// the correction's x component (zero on entry), exchange the halo, interpolate at every
    /// marker, then clear the cells written again.
    fn compute_gain<E: From<IbmError>>(
        &mut self,
        exchange: &mut impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        let slab = self.require_begun()?;
        let n = self.plan.len();
        let nx = slab.grid.nx;
        let own_w = slab.own_in_window();
        let (w0, w1) = (own_w.start * nx, own_w.end * nx);
        // Only the cells the plan spreads to become non-zero: clear those afterwards, not
        // whole slabs (which cost as much as a fluid sweep).
        self.plan.spread_arc(&mut self.dux[w0..w1]);
        for &(k, o) in &self.images {
            let (src, dst) = (w0 + o * nx, k * nx);
            self.dux.copy_within(src..src + nx, dst);
        }
        exchange(&mut self.dux, &mut self.duy)?;
        // duy is zero everywhere here (nothing was spread into it).
        self.gain.resize(n, 1.0);
        let dux = &self.dux;
        self.plan.map_entries(&mut self.gain, |e| {
            let g = self.plan.gather(e, |c| [dux[c], 0.0])[0];
            if g > 1.0 {
                1.0 / g
            } else {
                1.0
            }
        });
        {
            let (plan, dux) = (&self.plan, &mut self.dux[w0..w1]);
            plan.for_entry_cells(|c| dux[c] = 0.0);
        }
        for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
            self.dux[k * nx..(k + 1) * nx].fill(0.0);
        }
        Ok(())
    }

    /// Start the IBM step: resolve the stencils, interpolate ρ_b, zero the force field and
    /// the correction. Errors if the window is too small or a field has the wrong length.
    pub fn begin(
        &mut self,
        slab: Slab,
        kernel: DeltaKernel,
        markers: &MarkerSet,
        fields: WindowFields<'_>,
    ) -> Result<(), IbmError> {
        let nx = slab.grid.nx;
        let nw = slab.window.ny * nx;
        let own_w = slab.own_in_window();
        if self.begun && self.last_slab == Some(slab) {
            // Same shape as the last (successful) step: only the cells its plan spread to
            // are non-zero in the own rows; the other window rows (halo and images) are few.
            let w0 = own_w.start * nx;
            let dirty = self.correction_dirty;
            let (fx, fy, dux, duy) = (&mut self.fx, &mut self.fy, &mut self.dux, &mut self.duy);
            match (self.force_zeroed, dirty) {
                (true, false) => {
                    debug_assert!(
                        {
                            let mut zero = true;
                            self.plan
                                .for_entry_cells(|c| zero &= fx[c] == 0.0 && fy[c] == 0.0);
                            zero
                        },
                        "restore_zeroed_force_field: the field was not zero"
                    );
                }
                (true, true) => self.plan.for_entry_cells(|c| {
                    dux[w0 + c] = 0.0;
                    duy[w0 + c] = 0.0;
                }),
                (false, _) => self.plan.for_entry_cells(|c| {
                    fx[c] = 0.0;
                    fy[c] = 0.0;
                    if dirty {
                        dux[w0 + c] = 0.0;
                        duy[w0 + c] = 0.0;
                    }
                }),
            }
            if dirty {
                for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
                    self.dux[k * nx..(k + 1) * nx].fill(0.0);
                    self.duy[k * nx..(k + 1) * nx].fill(0.0);
                }
            }
        } else {
            for (v, n) in [
                (&mut self.fx, slab.own.ny * nx),
                (&mut self.fy, slab.own.ny * nx),
                (&mut self.dux, nw),
                (&mut self.duy, nw),
            ] {
                v.clear();
                v.resize(n, 0.0);
            }
        }
        // The arrays are now zero with the slab's shape, whatever fails below.
        self.correction_dirty = false;
        self.force_zeroed = false;
        self.begun = false;
        self.last_slab = Some(slab);
        self.plan.rebuild(slab, kernel, markers)?;
        fields.check(nw)?;
        let n = self.plan.len();
        self.rho_b.resize(n, 0.0);
        self.plan.interpolate_density(fields.rho, &mut self.rho_b)?;
        self.desired.clear();
        self.desired
            .extend((0..n).map(|k| markers.velocities()[self.plan.marker(k)]));
        self.ids.clear();
        self.ids.extend((0..n).map(|k| {
            let b = self.plan.marker(k);
            let p = &markers.particles()[markers.particle_of()[b] as usize];
            (p.id, (b - p.markers.start) as u32)
        }));
        for v in [&mut self.slip, &mut self.step_force, &mut self.force] {
            v.clear();
            v.resize(n, [0.0; 2]);
        }
        self.gain.clear();
        self.gain.resize(n, 1.0);
        self.images.clear();
        for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
            if let Some(o) = slab.global_row_of_window(k).and_then(|g| slab.own_row(g)) {
                self.images.push((k, o));
            }
        }
        self.iterations = 0;
        self.measured = false;
        self.begun = true;
        Ok(())
    }

    fn require_begun(&self) -> Result<Slab, IbmError> {
        match (self.begun, self.plan.slab()) {
            (true, Some(s)) => Ok(s),
            _ => Err(IbmError::Protocol("begin() must succeed first")),
        }
    }

    /// Interpolate the corrected velocity u* + Δu at the active markers (Δu must be
    /// complete on the window: after [`iterate_local`](Self::iterate_local) the caller must
    /// have exchanged its halo rows) and store the slips U_b − U(X_b). Returns this rank's
    /// max |U_b − U(X_b)| over markers with fluid support (0 if none); the caller reduces
    /// it with max over ranks (order-independent, hence deterministic).
    pub fn measure_slip(&mut self, fields: WindowFields<'_>) -> Result<f64, IbmError> {
        self.take_slips(fields, true)
    }

    /// [`measure_slip`](Self::measure_slip); the max only if `want_max` (else 0).
    fn take_slips(&mut self, fields: WindowFields<'_>, want_max: bool) -> Result<f64, IbmError> {
        self.require_begun()?;
        if self.correction_dirty {
            self.plan.interpolate_sum(
                fields.ux,
                fields.uy,
                &self.dux,
                &self.duy,
                &mut self.slip,
            )?;
        } else {
            // Δu = 0 everywhere: u* + Δu is u* (the same bits, but for the sign of a zero
            // sum, which no force or output can see: F = 2ρ(U_b − U) is added to +0).
            self.plan
                .interpolate(fields.ux, fields.uy, &mut self.slip)?;
        }
        let mut max: f64 = 0.0;
        for (k, (s, d)) in self.slip.iter_mut().zip(&self.desired).enumerate() {
            *s = [d[0] - s[0], d[1] - s[1]];
            if self.plan.support_weight(k) > 0.0 {
                if want_max {
                    max = max.max(s[0].hypot(s[1]));
                }
            } else {
                *s = [0.0; 2];
            }
        }
        self.measured = true;
        Ok(max)
    }

    /// One forcing iteration on this rank from the slips of the last
    /// [`measure_slip`](Self::measure_slip): F_b^k = 2ρ_b (U_b − U(X_b)) (paper Eq. 17),
    /// accumulated into the marker forces, spread into the own rows of the force field
    /// (paper Eqs. 15–16), and Δu = f/(2ρ) recomputed on the own rows and their images in
    /// the window. Afterwards the other halo rows of Δu are stale until the caller
    /// exchanges them.
    pub fn iterate_local(&mut self, fields: WindowFields<'_>) -> Result<(), IbmError> {
        self.iterate(fields, true)
    }

    /// [`iterate_local`](Self::iterate_local), forming Δu only if `correct` (nothing reads
    /// it after the last iteration of [`run_fixed`](Self::run_fixed)).
    fn iterate(&mut self, fields: WindowFields<'_>, correct: bool) -> Result<(), IbmError> {
        let slab = self.require_begun()?;
        if !self.measured {
            return Err(IbmError::Protocol(
                "measure_slip() must precede each iterate_local()",
            ));
        }
        let nx = slab.grid.nx;
        fields.check(slab.window.ny * nx)?;
        for ((((f, s), r), t), g) in self
            .step_force
            .iter_mut()
            .zip(&self.slip)
            .zip(&self.rho_b)
            .zip(self.force.iter_mut())
            .zip(&self.gain)
        {
            // The stored slip is U_b − U(X_b): Eq. 17 with the difference already taken.
            *f = direct_forcing(*r, *s, [0.0; 2]);
            if *g != 1.0 {
                *f = [f[0] * g, f[1] * g];
            }
            t[0] += f[0];
            t[1] += f[1];
        }
        self.plan
            .spread(&self.step_force, &mut self.fx, &mut self.fy)?;
        self.iterations += 1;
        self.measured = false;
        if !correct {
            return Ok(());
        }
        self.correction_dirty = true;
        let w0 = slab.own_in_window().start * nx;
        // f, hence Δu, is zero outside the cells spreading writes (zeroed at begin).
        let (fx, fy) = (&self.fx, &self.fy);
        let rho = &fields.rho[w0..w0 + fx.len()];
        let w1 = w0 + fx.len();
        let (dux, duy) = (&mut self.dux[w0..w1], &mut self.duy[w0..w1]);
        if self.plan.parallel() {
            let plan = &self.plan;
            dux.par_chunks_mut(nx)
                .zip(duy.par_chunks_mut(nx))
                .enumerate()
                .for_each(|(r, (du, dv))| {
                    let o = r * nx;
                    plan.for_row_cells(r, |c| {
                        du[c] = fx[o + c] / (2.0 * rho[o + c]);
                        dv[c] = fy[o + c] / (2.0 * rho[o + c]);
                    })
                });
        } else {
            self.plan.for_entry_cells(|c| {
                dux[c] = fx[c] / (2.0 * rho[c]);
                duy[c] = fy[c] / (2.0 * rho[c]);
            });
        }
        for &(k, o) in &self.images {
            let (src, dst) = (w0 + o * nx, k * nx);
            self.dux.copy_within(src..src + nx, dst);
            self.duy.copy_within(src..src + nx, dst);
        }
        Ok(())
    }

    /// [`MultiDirectForcing::run`] with a fixed number of iterations: the slip is measured
    /// locally before each iteration but not reduced over the ranks, and not measured after
    /// the last one (one interpolation pass and I + 1 reductions fewer per step); the
    /// forces are the same bits as `run` with `tol = 0`. The correction Δu of the last
    /// iteration is not formed (nor exchanged): [`correction`](Self::correction) then
    /// holds that of the iteration before.
    pub fn run_fixed<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        n_iter: usize,
        mut exchange: impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        if self.limit_gain && self.iterations == 0 {
            self.compute_gain(&mut exchange)?;
        }
        while self.iterations < n_iter {
            self.take_slips(fields, false)?;
            // Δu after the last iteration would be read by nobody: not formed, not sent.
            let last = self.iterations + 1 == n_iter;
            self.iterate(fields, !last)?;
            if !last {
                exchange(&mut self.dux, &mut self.duy)?;
            }
        }
        Ok(())
    }

    /// Run the whole multi-direct forcing loop of the protocol (step 3). `exchange` must
    /// fill the halo rows of the correction (window arrays Δu_x, Δu_y, row-major
    /// `window.ny × nx`; rows to fill: [`halo_rows`](Self::halo_rows)) from the owning
    /// ranks; `max_over_ranks` returns the max of its argument over all ranks. On one rank
    /// pass `|_, _| Ok(())` and `|s| s`.
    pub fn run<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        n_iter: usize,
        tol: f64,
        mut exchange: impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
        mut max_over_ranks: impl FnMut(f64) -> f64,
    ) -> Result<ForcingReport, E> {
        let mut report = ForcingReport::default();
        if self.limit_gain && self.iterations == 0 {
            self.compute_gain(&mut exchange)?;
        }
        loop {
            let s = max_over_ranks(self.measure_slip(fields)?);
            report.slip.push(s);
            if self.iterations >= n_iter || s < tol {
                break;
            }
            self.iterate_local(fields)?;
            exchange(&mut self.dux, &mut self.duy)?;
        }
        report.iterations = self.iterations;
        Ok(report)
    }

    /// Forcing iterations done since [`begin`](Self::begin).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The force density on the own rows (row-major `own.ny × nx`, lattice units), to be
    /// added to the fluid's Guo forcing.
    pub fn force_field(&self) -> (&[f64], &[f64]) {
        (&self.fx, &self.fy)
    }

    /// Take the force field buffers (as [`force_field`](Self::force_field)) without a copy,
    /// e.g. to hand them to the fluid sweep; give them back unchanged with
    /// [`restore_force_field`](Self::restore_force_field) before the next
    /// [`begin`](Self::begin), which then clears only the cells the last plan spread to.
    pub fn take_force_field(&mut self) -> (Vec<f64>, Vec<f64>) {
        (std::mem::take(&mut self.fx), std::mem::take(&mut self.fy))
    }

    /// Return the buffers of [`take_force_field`](Self::take_force_field). Anything else
    /// (e.g. empty vectors) makes the next [`begin`](Self::begin) start from fresh zeros.
    pub fn restore_force_field(&mut self, (fx, fy): (Vec<f64>, Vec<f64>)) {
        let n = self.last_slab.map(|s| s.own.ny * s.grid.nx);
        if Some(fx.len()) != n || Some(fy.len()) != n {
            self.last_slab = None;
        }
        self.fx = fx;
        self.fy = fy;
        self.force_zeroed = false;
    }

    /// [`restore_force_field`](Self::restore_force_field) of buffers that the caller
    /// zeroed everywhere (e.g. the fluid sweep, which clears the field where it used it:
    /// [`crate::lbm::stream_collide_rows_clearing`]), so the next [`begin`](Self::begin)
    /// need not clear them. Checked at the last plan's cells in debug builds.
    pub fn restore_zeroed_force_field(&mut self, field: (Vec<f64>, Vec<f64>)) {
        self.restore_force_field(field);
        self.force_zeroed = true;
    }

    /// The velocity correction Δu on the window (row-major `window.ny × nx`).
    pub fn correction(&self) -> (&[f64], &[f64]) {
        (&self.dux, &self.duy)
    }

    /// Mutable correction on the window, for the caller's halo exchange: write the rows
    /// listed by [`halo_rows`](Self::halo_rows) with the owning ranks' values; do not
    /// change the own rows.
    pub fn correction_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.dux, &mut self.duy)
    }

    /// The window rows the caller must fill after each [`iterate_local`](Self::iterate_local),
    /// as (window row, global row): every window row that is neither an own row, nor an
    /// image of one, nor beyond a wall.
    pub fn halo_rows(&self) -> Vec<(usize, usize)> {
        let Some(slab) = self.plan.slab() else {
            return Vec::new();
        };
        let own_w = slab.own_in_window();
        (0..slab.window.ny)
            .filter(|k| !own_w.contains(k))
            .filter_map(|k| slab.global_row_of_window(k).map(|g| (k, g)))
            .filter(|&(_, g)| slab.own_row(g).is_none())
            .collect()
    }

    /// The stencil plan of this step.
    pub fn plan(&self) -> &StencilPlan {
        &self.plan
    }

    /// Total force density F_b (sum over the iterations) of each active marker, as
    /// (marker index in the set, F_b), in marker order.
    pub fn marker_forces(&self) -> impl Iterator<Item = (usize, [f64; 2])> + '_ {
        self.force
            .iter()
            .enumerate()
            .map(|(k, f)| (self.plan.marker(k), *f))
    }

    /// Marker densities ρ_b of the active markers.
    pub fn marker_densities(&self) -> &[f64] {
        &self.rho_b
    }

    /// Slips U_b − U(X_b) of the active markers at the last [`measure_slip`](Self::measure_slip).
    pub fn slips(&self) -> &[[f64; 2]] {
        &self.slip
    }

    /// The forces of the markers whose home row this rank owns (each marker is home on
    /// exactly one rank), in marker order; the particle owners need them for
    /// [`particle_loads`](crate::ibm::particle_loads).
    pub fn home_forces(&self) -> impl Iterator<Item = HomeForce> + '_ {
        (0..self.plan.len())
            .filter(|&k| self.plan.is_home(k))
            .map(|k| HomeForce {
                particle: self.ids[k].0,
                index: self.ids[k].1,
                force: self.force[k],
            })
    }

    /// Write the total force of every active marker into `out[marker index]` (length =
    /// markers in the set). On a single rank every marker in the lattice is active, so this
    /// is the complete input of [`particle_loads`](crate::ibm::particle_loads).
    pub fn marker_forces_into(&self, out: &mut [[f64; 2]]) -> Result<(), IbmError> {
        if out.len() != self.plan.n_markers {
            return Err(IbmError::Length {
                what: "marker force output",
                got: out.len(),
                expected: self.plan.n_markers,
            });
        }
        for (b, f) in self.marker_forces() {
            out[b] = f;
        }
        Ok(())
    }
}
