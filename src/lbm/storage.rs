//! Structure-of-arrays storage of the D2Q9 populations of one slab, with one halo layer.
//!
//! A slab holds `ny` local rows of `nx` cells (global rows `y0 .. y0+ny`) plus one halo row
//! below and above and one halo column left and right, for two lattices (source and
//! destination of the two-lattice pull scheme). Coordinates are local: x ∈ −1..=nx,
//! y ∈ −1..=ny, where −1 and nx / ny are halo cells.
//!
//! Layout: plane (lattice l, direction q) is a contiguous block of `(ny+2)·(nx+2)` f64 in
//! row-major order (x fastest). Consecutive planes are staggered by 192 B modulo 4 KiB so the
//! 18 concurrent streams of the kernel do not alias in the L1 cache (4K aliasing).
//!
//! The populations stored are **post-collision** values of the last completed step; the
//! pre-collision state seen by the next collision is obtained by pulling,
//! f_i(x) = f_i^*(x − c_i) (see [`crate::lbm::stream`]).

use super::lattice::Q;

/// Two lattices of D2Q9 populations for one slab, with halo rows and columns.
#[derive(Clone)]
pub struct Populations {
    nx: usize,
    ny: usize,
    stride: usize,
    plane: usize,
    data: Vec<f64>,
    cur: usize,
}

impl Populations {
    /// Allocate a slab of `nx` × `ny` interior cells, all populations zero.
    pub fn new(nx: usize, ny: usize) -> Self {
        let stride = nx + 2;
        let n = stride * (ny + 2);
        // Round the plane to 4 KiB (512 f64) then add 192 B: plane k starts at k·192 B mod 4 KiB.
        let plane = n.div_ceil(512) * 512 + 24;
        let data = vec![0.0; 2 * Q * plane];
        advise_huge_pages(&data);
        Self {
            nx,
            ny,
            stride,
            plane,
            data,
            cur: 0,
        }
    }

    /// Interior width (cells).
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Interior local rows.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Elements between the starts of two padded rows (nx + 2).
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Offset of cell (x, y) inside a plane; x ∈ −1..=nx, y ∈ −1..=ny.
    #[inline(always)]
    pub fn cell(&self, x: isize, y: isize) -> usize {
        debug_assert!(x >= -1 && x <= self.nx as isize && y >= -1 && y <= self.ny as isize);
        ((y + 1) as usize) * self.stride + (x + 1) as usize
    }

    #[inline(always)]
    fn base(&self, lattice: usize, q: usize) -> usize {
        (lattice * Q + q) * self.plane
    }

    /// Current (post-collision) population f_q at (x, y).
    #[inline(always)]
    pub fn get(&self, q: usize, x: isize, y: isize) -> f64 {
        self.data[self.base(self.cur, q) + self.cell(x, y)]
    }

    /// Set the current population f_q at (x, y).
    #[inline(always)]
    pub fn set(&mut self, q: usize, x: isize, y: isize, v: f64) {
        let i = self.base(self.cur, q) + self.cell(x, y);
        self.data[i] = v;
    }

    /// Swap source and destination lattices after a stream–collide sweep.
    pub fn swap(&mut self) {
        self.cur ^= 1;
    }

    /// Raw pointers to the 9 planes of the current (source) and the other (destination)
    /// lattice, for the stream–collide kernel.
    pub(crate) fn planes_mut(&mut self) -> ([*const f64; Q], [*mut f64; Q]) {
        let src_l = self.cur;
        let dst_l = self.cur ^ 1;
        let base = self.data.as_mut_ptr();
        let mut src = [std::ptr::null::<f64>(); Q];
        let mut dst = [std::ptr::null_mut::<f64>(); Q];
        for q in 0..Q {
            // SAFETY: offsets are within `data` (2·Q planes of `plane` elements).
            unsafe {
                src[q] = base.add((src_l * Q + q) * self.plane) as *const f64;
                dst[q] = base.add((dst_l * Q + q) * self.plane);
            }
        }
        (src, dst)
    }

    /// Elements of one padded plane (`stride · (ny + 2)`).
    pub fn plane_len(&self) -> usize {
        self.stride * (self.ny + 2)
    }

    /// The current plane of direction q (padded layout, see [`Populations::cell`]).
    pub fn plane(&self, q: usize) -> &[f64] {
        let b = self.base(self.cur, q);
        &self.data[b..b + self.stride * (self.ny + 2)]
    }

    /// Mutable current plane of direction q.
    pub fn plane_mut(&mut self, q: usize) -> &mut [f64] {
        let b = self.base(self.cur, q);
        let n = self.stride * (self.ny + 2);
        &mut self.data[b..b + n]
    }

    /// Copy the interior (no halo) of the current lattice into `out`, ordered
    /// `[y][q][x]` — the checkpoint layout: rows first (so slabs are contiguous blocks),
    /// independent of padding.
    pub fn export_interior(&self, out: &mut Vec<f64>) {
        out.clear();
        out.reserve(Q * self.nx * self.ny);
        for y in 0..self.ny as isize {
            let c = self.cell(0, y);
            for q in 0..Q {
                out.extend_from_slice(&self.plane(q)[c..c + self.nx]);
            }
        }
    }

    /// Inverse of [`Populations::export_interior`].
    pub fn import_interior(&mut self, data: &[f64]) {
        assert_eq!(data.len(), Q * self.nx * self.ny);
        let nx = self.nx;
        for y in 0..self.ny as isize {
            let c = self.cell(0, y);
            for q in 0..Q {
                let src = &data[(y as usize * Q + q) * nx..][..nx];
                self.plane_mut(q)[c..c + nx].copy_from_slice(src);
            }
        }
    }
}

/// Ask the kernel to back `data` with transparent huge pages (2 MiB on x86-64) where it
/// can (Linux with THP in `madvise` mode, as Debian ships it; elsewhere a no-op). The
/// 18 population planes span tens of MiB: with 4 KiB pages the short row pieces the
/// immersed boundary reads near each particle miss the TLB on nearly every plane.
/// Called before the first write, so the pages are faulted in huge. A hint only: the
/// values are the same either way.
fn advise_huge_pages(data: &[f64]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let (start, len) = (data.as_ptr() as usize, std::mem::size_of_val(data));
        // The 2 MiB-aligned part of the buffer (madvise wants a page-aligned start).
        let a = start.div_ceil(HUGE) * HUGE;
        let b = (start + len) / HUGE * HUGE;
        if b > a {
            // SAFETY: [a, b) lies inside `data`'s allocation; MADV_HUGEPAGE changes how
            // the pages are backed, never their contents.
            unsafe {
                libc::madvise(a as *mut libc::c_void, b - a, libc::MADV_HUGEPAGE);
            }
        }
    }
}
