//! The stencil plan of one IBM step: each marker's kernel stencil resolved against the
//! rank's slab (kernel weights along x and y, global columns, window and own rows, which
//! markers are home here), and for large sets the per-own-row lists of the markers whose
//! stencils cover the row, in marker order (for the row-parallel loops).

use rayon::prelude::*;

use crate::ibm::grid::Slab;
use crate::ibm::kernel::{DeltaKernel, MAX_SUPPORT};
use crate::ibm::markers::MarkerSet;
use crate::ibm::IbmError;

pub(super) const NONE: u32 = u32::MAX;

/// One marker's stencil, resolved against a slab: what the stencil loops read (the
/// marker's index, whether it is home here and its support weight are kept apart, in
/// [`StencilPlan`]'s per-marker arrays, so the loops that need only those do not stream
/// every stencil through the cache).
#[derive(Clone, Copy, Debug)]
pub(super) struct Entry {
    /// s_b h (lattice units).
    pub(super) ds: f64,
    /// Global column of each stencil column, NONE beyond a wall.
    pub(super) cols: [u32; MAX_SUPPORT],
    /// Window row of each stencil row, NONE beyond a wall.
    pub(super) wrows: [u32; MAX_SUPPORT],
    /// Own row (index among the own rows) of each stencil row, NONE if not own.
    orows: [u32; MAX_SUPPORT],
    /// δ weights along x and y.
    pub(super) wx: [f64; MAX_SUPPORT],
    pub(super) wy: [f64; MAX_SUPPORT],
}

impl Entry {
    /// No marker, no cells.
    const UNUSED: Entry = Entry {
        ds: 0.0,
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
    pub(super) kernel: DeltaKernel,
    pub(super) entries: Vec<Entry>,
    /// Per entry: the marker's index in the set.
    marker_of: Vec<u32>,
    /// Per entry: whether this rank reports the marker's force (its home row is own).
    home: Vec<bool>,
    /// Per entry: Σ of the weights of the stencil points inside the lattice (1 away from
    /// walls, 0 for a marker with no fluid cell).
    pub(super) support: Vec<f64>,
    /// CSR over own rows: items `row_start[r]..row_start[r + 1]` of `row_items`.
    pub(super) row_start: Vec<u32>,
    /// (entry, stencil row k) pairs, in entry (= marker) order within each own row.
    pub(super) row_items: Vec<(u32, u8)>,
    pub(super) n_markers: usize,
    resolved: Vec<Result<Option<Resolved>, IbmError>>,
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

/// Ask the cache for the line holding `s[i]` (a hint: no effect on any value; an index
/// beyond `s` is clamped away, never dereferenced).
#[inline(always)]
pub(super) fn prefetch(s: &[f64], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < s.len() {
        // SAFETY: `_mm_prefetch` only hints the cache; the pointer is in bounds.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                s.as_ptr().add(i).cast(),
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (s, i);
}

/// How many entries ahead the serial stencil loops prefetch their cells: the window
/// fields of a marker's stencil are rarely in cache (they were formed a sweep ago), and
/// a loop that waits for each in turn spends most of its time on memory latency.
pub(super) const PREFETCH_AHEAD: usize = 16;

impl Entry {
    /// Prefetch the first cell of each window row of this stencil in each of `fields`
    /// (the rows' other cells are on the same or the next line).
    #[inline(always)]
    pub(super) fn prefetch_window(&self, w: usize, nx: usize, fields: &[&[f64]]) {
        let c = if self.cols[0] != NONE {
            self.cols[0]
        } else {
            self.cols[1]
        };
        if c == NONE {
            return;
        }
        for &r in self.wrows[..w].iter().filter(|&&r| r != NONE) {
            let i = r as usize * nx + c as usize;
            for f in fields {
                prefetch(f, i);
            }
        }
    }

    /// Prefetch the first own-row cell of each own row of this stencil in `fx` and `fy`.
    #[inline(always)]
    pub(super) fn prefetch_own(&self, w: usize, nx: usize, fx: &[f64], fy: &[f64]) {
        let c = if self.cols[0] != NONE {
            self.cols[0]
        } else {
            self.cols[1]
        };
        if c == NONE {
            return;
        }
        for &r in self.orows[..w].iter().filter(|&&r| r != NONE) {
            let i = r as usize * nx + c as usize;
            prefetch(fx, i);
            prefetch(fy, i);
        }
    }

    /// Call `f(cell, k, a)` for the own-row cells of this stencil (cell = `r * nx +
    /// column` among the own rows; stencil row k, column a), rows outer, columns inner.
    #[inline]
    pub(super) fn for_own_cells(&self, w: usize, nx: usize, f: impl FnMut(usize, usize, usize)) {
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
}

/// A resolved active marker: its stencil, whether it is home here, its support weight.
type Resolved = (Entry, bool, f64);

/// The stencil of marker `b` on `slab`, or `None` if the marker is not active there.
fn resolve(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
) -> Result<Option<Resolved>, IbmError> {
    let mut e = Entry::UNUSED;
    Ok(resolve_into(slab, kernel, markers, b, &mut e)?.map(|(home, sw)| (e, home, sw)))
}

/// [`resolve`] into `e`: (home, support weight) if the marker is active. The serial loop
/// resolves straight into the plan's entry list, without moving each entry through a
/// `Result<Option<_>>` (the profile had put most of the stencils' time on those copies).
fn resolve_into(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
    e: &mut Entry,
) -> Result<Option<(bool, f64)>, IbmError> {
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
) -> Result<Option<(bool, f64)>, IbmError> {
    let (w, grid) = (W, slab.grid);
    let p = markers.positions()[b];
    let sy = kernel.stencil(p[1]);
    let home = slab.own_row(markers.home_row(b, &grid)).is_some();
    let touches = (0..w).any(|k| {
        grid.wrap_row(sy.start + k as isize)
            .is_some_and(|g| slab.own_row(g).is_some())
    });
    if !(home || touches) {
        return Ok(None);
    }
    let sx = kernel.stencil(p[0]);
    *e = Entry {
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
    Ok(Some((home, sw)))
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
        self.marker_of.clear();
        self.home.clear();
        self.support.clear();
        self.row_start.clear();
        self.row_items.clear();
        self.par = false;
        self.n_markers = markers.len();
        if !worth_parallel(markers.len()) {
            // Small sets: a parallel resolve costs more in hand-overs than it saves.
            for b in 0..markers.len() {
                self.entries.push(Entry::UNUSED);
                let e = self.entries.last_mut().expect("just pushed");
                match resolve_into(&slab, kernel, markers, b, e)? {
                    Some((home, sw)) => {
                        self.marker_of.push(b as u32);
                        self.home.push(home);
                        self.support.push(sw);
                    }
                    None => {
                        self.entries.pop();
                    }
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
            for (b, r) in self.resolved.drain(..).enumerate() {
                if let Some((e, home, sw)) = r? {
                    self.entries.push(e);
                    self.marker_of.push(b as u32);
                    self.home.push(home);
                    self.support.push(sw);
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
        self.marker_of[k] as usize
    }

    /// Whether this rank reports the force of active marker `k` (its home row is owned).
    pub fn is_home(&self, k: usize) -> bool {
        self.home[k]
    }

    /// Σ of active marker `k`'s kernel weights over the cells inside the lattice: 1 to
    /// round-off away from walls, less near a wall, 0 for a marker with no fluid cell.
    pub fn support_weight(&self, k: usize) -> f64 {
        self.support[k]
    }

    /// Call `f(column)` for every cell of own row `r` that spreading writes (a cell may
    /// come more than once).
    pub(super) fn for_row_cells(&self, r: usize, mut f: impl FnMut(usize)) {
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
    pub(super) fn for_entry_cells(&self, mut f: impl FnMut(usize)) {
        let (w, nx) = (self.kernel.support(), self.nx());
        for e in &self.entries {
            e.for_own_cells(w, nx, |c, _, _| f(c));
        }
    }

    /// `out[k] = f(entry k)` for every active marker, in parallel for large sets.
    pub(super) fn map_entries<T: Send>(&self, out: &mut [T], f: impl Fn(&Entry) -> T + Sync) {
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
    pub(super) fn parallel(&self) -> bool {
        self.par
    }

    /// Cells per row (0 before the first build).
    pub(super) fn nx(&self) -> usize {
        self.slab.map_or(0, |s| s.grid.nx)
    }

    /// Cells of the window (own rows plus halo) of the slab.
    fn window_len(&self) -> usize {
        self.slab.map_or(0, |s| s.window.ny * s.grid.nx)
    }

    /// Cells of the own rows of the slab.
    pub(super) fn own_len(&self) -> usize {
        self.slab.map_or(0, |s| s.own.ny * s.grid.nx)
    }

    /// Errors with [`IbmError::Length`] unless `s` has one value per window cell.
    pub(super) fn check_window(&self, what: &'static str, s: &[f64]) -> Result<(), IbmError> {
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

    /// Errors with [`IbmError::Length`] unless `s` has one value per active marker.
    pub(super) fn check_out<T>(&self, what: &'static str, s: &[T]) -> Result<(), IbmError> {
        if s.len() != self.len() {
            return Err(IbmError::Length {
                what,
                got: s.len(),
                expected: self.len(),
            });
        }
        Ok(())
    }
}
