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

/// The stencils of a plan, stored for the kernel's support W (2, 3 or 4 points per axis):
/// a two-point stencil is one 64-byte cache line, where one sized for the widest kernel
/// took 120 bytes (and the stencil loops stream every stencil from memory several times
/// per step).
#[derive(Clone, Debug)]
pub(super) enum Entries {
    /// Support 2 (the two-point kernel).
    W2(Vec<Entry<2>>),
    /// Support 3 (Roma).
    W3(Vec<Entry<3>>),
    /// Support 4 (Peskin and wider, up to [`MAX_SUPPORT`]).
    W4(Vec<Entry<MAX_SUPPORT>>),
}

impl Default for Entries {
    fn default() -> Self {
        Entries::W2(Vec::new())
    }
}

/// `with_entries!(entries, |v| body)`: `body` with `v` bound to the stencil vector of
/// whichever support the plan has (the body is compiled once per support, so its loops
/// have constant bounds and unroll).
macro_rules! with_entries {
    ($entries:expr, |$v:ident| $body:expr) => {
        match $entries {
            $crate::ibm::forcing::stencil::Entries::W2($v) => $body,
            $crate::ibm::forcing::stencil::Entries::W3($v) => $body,
            $crate::ibm::forcing::stencil::Entries::W4($v) => $body,
        }
    };
}
pub(super) use with_entries;

/// Moving a plan's stencil vector in and out of [`Entries`] for one support.
pub(super) trait Stored: Sized {
    /// The vector held for this support (emptied), or a new one.
    fn take(e: &mut Entries) -> Vec<Self>;
    /// Wrap the vector.
    fn wrap(v: Vec<Self>) -> Entries;
}

macro_rules! stored {
    ($w:expr, $var:ident) => {
        impl Stored for Entry<$w> {
            fn take(e: &mut Entries) -> Vec<Self> {
                match std::mem::take(e) {
                    Entries::$var(mut v) => {
                        v.clear();
                        v
                    }
                    _ => Vec::new(),
                }
            }
            fn wrap(v: Vec<Self>) -> Entries {
                Entries::$var(v)
            }
        }
    };
}
stored!(2, W2);
stored!(3, W3);
stored!(MAX_SUPPORT, W4);

/// `out[k] = f(&v[k])` for every stencil, on the pool's threads when `par`.
pub(super) fn map_over<E: Sync, T: Send>(
    v: &[E],
    par: bool,
    out: &mut [T],
    f: impl Fn(&E) -> T + Sync,
) {
    if par {
        out.par_iter_mut()
            .zip(v.par_iter())
            .with_min_len(256)
            .for_each(|(o, e)| *o = f(e));
    } else {
        for (o, e) in out.iter_mut().zip(v) {
            *o = f(e);
        }
    }
}

/// One marker's stencil, resolved against a slab: what the stencil loops read (the
/// marker's index, whether it is home here and its support weight are kept apart, in
/// [`StencilPlan`]'s per-marker arrays, so the loops that need only those do not stream
/// every stencil through the cache).
/// W is the kernel's support (points per axis).
#[derive(Clone, Copy, Debug)]
pub(super) struct Entry<const W: usize> {
    /// s_b h (lattice units).
    pub(super) ds: f64,
    /// Global column of each stencil column, NONE beyond a wall.
    pub(super) cols: [u32; W],
    /// Window row of each stencil row, NONE beyond a wall.
    pub(super) wrows: [u32; W],
    /// Own row (index among the own rows) of each stencil row, NONE if not own.
    pub(super) orows: [u32; W],
    /// δ weights along x and y.
    pub(super) wx: [f64; W],
    pub(super) wy: [f64; W],
}

impl<const W: usize> Entry<W> {
    /// No marker, no cells.
    const UNUSED: Entry<W> = Entry {
        ds: 0.0,
        cols: [NONE; W],
        wrows: [NONE; W],
        orows: [NONE; W],
        wx: [0.0; W],
        wy: [0.0; W],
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
    pub(super) entries: Entries,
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

impl<const W: usize> Entry<W> {
    /// The first valid stencil column, if any.
    #[inline(always)]
    fn first_col(&self) -> Option<u32> {
        self.cols.iter().copied().find(|&c| c != NONE)
    }

    /// Prefetch the first cell of each window row of this stencil in each of `fields`
    /// (the rows' other cells are on the same or the next line).
    #[inline(always)]
    pub(super) fn prefetch_window(&self, nx: usize, fields: &[&[f64]]) {
        let Some(c) = self.first_col() else {
            return;
        };
        for &r in self.wrows.iter().filter(|&&r| r != NONE) {
            let i = r as usize * nx + c as usize;
            for f in fields {
                prefetch(f, i);
            }
        }
    }

    /// Prefetch the first own-row cell of each own row of this stencil in `fx` and `fy`.
    #[inline(always)]
    pub(super) fn prefetch_own(&self, nx: usize, fx: &[f64], fy: &[f64]) {
        let Some(c) = self.first_col() else {
            return;
        };
        for &r in self.orows.iter().filter(|&&r| r != NONE) {
            let i = r as usize * nx + c as usize;
            prefetch(fx, i);
            prefetch(fy, i);
        }
    }

    /// Call `f(cell, k, a)` for the own-row cells of this stencil (cell = `r * nx +
    /// column` among the own rows; stencil row k, column a), rows outer, columns inner.
    /// With the support a constant the loops unroll: the stencil loops of a step spent
    /// much of their time on loop control for 2 × 2 stencils.
    #[inline(always)]
    pub(super) fn for_own_cells(&self, nx: usize, mut f: impl FnMut(usize, usize, usize)) {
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
type Resolved<const W: usize> = (Entry<W>, bool, f64);

/// The stencil of marker `b` on `slab`, or `None` if the marker is not active there.
fn resolve<const W: usize>(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
) -> Result<Option<Resolved<W>>, IbmError> {
    let mut e = Entry::UNUSED;
    Ok(resolve_into::<W>(slab, kernel, markers, b, &mut e)?.map(|(home, sw)| (e, home, sw)))
}

/// [`resolve`] into `e` for a kernel of support `W` (loops with constant bounds unroll):
/// (home, support weight) if the marker is active. The serial loop resolves straight
/// into the plan's entry list, without moving each entry through a `Result<Option<_>>`
/// (the profile had put most of the stencils' time on those copies).
#[inline(always)]
fn resolve_into<const W: usize>(
    slab: &Slab,
    kernel: DeltaKernel,
    markers: &MarkerSet,
    b: usize,
    e: &mut Entry<W>,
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
    // The entry is formed in locals and stored once: filled in place, its u32 pieces were
    // stored one by one and read back as whole arrays for the support sum below, two
    // store-to-load forwarding stalls that `perf annotate` put at about 40 % of the
    // plan's samples (500-polygon case, falling).
    let (mut cols, mut wrows, mut orows) = ([NONE; W], [NONE; W], [NONE; W]);
    let wx: [f64; W] = std::array::from_fn(|k| sx.weights[k]);
    let wy: [f64; W] = std::array::from_fn(|k| sy.weights[k]);
    for k in 0..w {
        if let Some(c) = grid.wrap_col(sx.start + k as isize) {
            cols[k] = c as u32;
        }
        if let Some(g) = grid.wrap_row(sy.start + k as isize) {
            if let Some(r) = slab.own_row(g) {
                orows[k] = r as u32;
            }
            match slab.window_row(g) {
                Some(r) => wrows[k] = r as u32,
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
    // Plain index loops over the locals: with the filtered iterators of before, the sum
    // went through the stack at every term. The same terms in the same order.
    let mut sw = 0.0;
    for k in 0..W {
        if wrows[k] == NONE {
            continue;
        }
        for a in 0..W {
            if cols[a] != NONE {
                sw += wy[k] * wx[a];
            }
        }
    }
    *e = Entry {
        ds: markers.arc_lengths()[b],
        cols,
        wrows,
        orows,
        wx,
        wy,
    };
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
        self.marker_of.clear();
        self.home.clear();
        self.support.clear();
        self.row_start.clear();
        self.row_items.clear();
        self.par = false;
        self.n_markers = markers.len();
        match w {
            2 => self.rebuild_w::<2>(slab, kernel, markers),
            3 => self.rebuild_w::<3>(slab, kernel, markers),
            _ => self.rebuild_w::<MAX_SUPPORT>(slab, kernel, markers),
        }
    }

    /// [`rebuild`](Self::rebuild) for a kernel of support `W`.
    fn rebuild_w<const W: usize>(
        &mut self,
        slab: Slab,
        kernel: DeltaKernel,
        markers: &MarkerSet,
    ) -> Result<(), IbmError>
    where
        Entry<W>: Stored,
    {
        let mut entries = <Entry<W> as Stored>::take(&mut self.entries);
        let r = self.resolve_all::<W>(&mut entries, slab, kernel, markers);
        self.entries = Stored::wrap(entries);
        r?;
        // Own-row lists, filled in entry order so each cell sees its markers in marker order;
        // only the row-parallel loops read them.
        self.par = worth_parallel(self.len());
        if !self.par {
            return Ok(());
        }
        let own = slab.own.ny;
        self.row_start.clear();
        self.row_start.resize(own + 1, 0);
        let Self {
            entries,
            row_start,
            row_items,
            fill,
            ..
        } = self;
        with_entries!(&*entries, |v| {
            for e in v {
                for &r in e.orows.iter().filter(|&&r| r != NONE) {
                    row_start[r as usize + 1] += 1;
                }
            }
            for r in 0..own {
                row_start[r + 1] += row_start[r];
            }
            row_items.clear();
            row_items.resize(row_start[own] as usize, (0, 0));
            fill.clear();
            fill.extend_from_slice(&row_start[..own]);
            for (i, e) in v.iter().enumerate() {
                for (k, &r) in e.orows.iter().enumerate().filter(|(_, &r)| r != NONE) {
                    let r = r as usize;
                    row_items[fill[r] as usize] = (i as u32, k as u8);
                    fill[r] += 1;
                }
            }
        });
        Ok(())
    }

    /// Resolve every marker into `entries` (empty on entry) and the per-marker arrays.
    fn resolve_all<const W: usize>(
        &mut self,
        entries: &mut Vec<Entry<W>>,
        slab: Slab,
        kernel: DeltaKernel,
        markers: &MarkerSet,
    ) -> Result<(), IbmError> {
        if !worth_parallel(markers.len()) {
            // Small sets: a parallel resolve costs more in hand-overs than it saves.
            for b in 0..markers.len() {
                entries.push(Entry::UNUSED);
                let e = entries.last_mut().expect("just pushed");
                match resolve_into::<W>(&slab, kernel, markers, b, e)? {
                    Some((home, sw)) => {
                        self.marker_of.push(b as u32);
                        self.home.push(home);
                        self.support.push(sw);
                    }
                    None => {
                        entries.pop();
                    }
                }
            }
        } else {
            // Resolve every marker in parallel (weights need square roots), keep the active
            // ones in marker order; the first error in marker order wins.
            let resolved: Vec<Result<Option<Resolved<W>>, IbmError>> = (0..markers.len())
                .into_par_iter()
                .with_min_len(512)
                .map(|b| resolve::<W>(&slab, kernel, markers, b))
                .collect();
            for (b, r) in resolved.into_iter().enumerate() {
                if let Some((e, home, sw)) = r? {
                    entries.push(e);
                    self.marker_of.push(b as u32);
                    self.home.push(home);
                    self.support.push(sw);
                }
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
        self.marker_of.len()
    }

    /// Whether no marker is active on this rank.
    pub fn is_empty(&self) -> bool {
        self.marker_of.is_empty()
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

    /// Arc length s_b h of active marker `k` (lattice units), the weight of its spread force.
    pub fn arc_length(&self, k: usize) -> f64 {
        with_entries!(&self.entries, |v| v[k].ds)
    }

    /// Call `f(column)` for every cell of own row `r` that spreading writes (a cell may
    /// come more than once).
    pub(super) fn for_row_cells(&self, r: usize, mut f: impl FnMut(usize)) {
        let items = &self.row_items[self.row_start[r] as usize..self.row_start[r + 1] as usize];
        with_entries!(&self.entries, |v| {
            for &(i, _) in items {
                let e = &v[i as usize];
                for &c in e.cols.iter().filter(|&&c| c != NONE) {
                    f(c as usize);
                }
            }
        })
    }

    /// Call `f(cell)` for every own-row cell (index `r * nx + column` among the own rows)
    /// that spreading writes, entry by entry (a cell may come more than once).
    pub(super) fn for_entry_cells(&self, mut f: impl FnMut(usize)) {
        let nx = self.nx();
        with_entries!(&self.entries, |v| {
            for e in v {
                e.for_own_cells(nx, |c, _, _| f(c));
            }
        })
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
