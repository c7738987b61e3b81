//! Broad phase: axis-aligned bounding boxes and a uniform cell list (paper, Fig. 3, S3–S4).
//!
//! Each box is inserted into every cell it overlaps (so big static obstacles need no special
//! case); a pair is reported only from the one cell that holds the lower-left corner of the
//! intersection of the two boxes, so no de-duplication is needed. Particles are visited in
//! increasing id and each one's partners (with larger id) are sorted, so the output is sorted by
//! `(id_a, id_b)` whatever the storage order. Cost: O(N) for bounded size ratio and density
//! (plus a sort of the few partners of each particle).

use crate::geometry::Vec2;

/// Up to this many particles, [`BroadPhase::pairs`] tests every pair instead of binning:
/// the same pairs in the same order, without building a cell list.
const BRUTE_FORCE_MAX: usize = 24;

pub use crate::geometry::Aabb;

/// Larger side length of a box, m.
#[inline]
pub fn extent(b: &Aabb) -> f64 {
    (b.max.x - b.min.x).max(b.max.y - b.min.y)
}

/// Reusable cell-list broad phase (keeps its buffers between calls).
#[derive(Debug, Clone, Default)]
pub struct BroadPhase {
    cell_start: Vec<usize>,
    cell_items: Vec<usize>,
    scratch: Vec<usize>,
    pair_buf: Vec<(usize, usize)>,
    /// Cell size of the last call, m.
    pub cell_size: f64,
    /// Grid dimensions of the last call.
    pub dims: (usize, usize),
}

impl BroadPhase {
    /// A broad phase with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Candidate pairs of storage indices `(i, j)` with `ids[i] < ids[j]` whose boxes overlap,
    /// sorted by `(ids[i], ids[j])`.
    ///
    /// `boxes[i]` and `ids[i]` describe particle `i`; `order` lists the storage indices in
    /// increasing id; `keep(i, j)` filters pairs (e.g. fixed–fixed, ghost–ghost). The cell size
    /// is the largest box side of the particles with `sizing[i] == true` (the mobile ones), or of
    /// all when none is; it is enlarged if the grid would exceed 4N + 64 cells.
    #[allow(clippy::too_many_arguments)]
    pub fn pairs(
        &mut self,
        boxes: &[Aabb],
        ids: &[u64],
        order: &[usize],
        sizing: &[bool],
        mut keep: impl FnMut(usize, usize) -> bool,
        out: &mut Vec<(usize, usize)>,
    ) {
        out.clear();
        let n = boxes.len();
        if n < 2 {
            return;
        }
        if order.len() <= BRUTE_FORCE_MAX {
            // A few particles (the sub-cycles' touching clusters, a small pile): every
            // pair, in the same order as the cell list gives (by the first's id, then the
            // second's): `order` is increasing in id, so each one's partners are those
            // after it, already in order.
            for (k, &i) in order.iter().enumerate() {
                let bi = boxes[i];
                for &j in &order[k + 1..] {
                    // (Equal ids: a box and its periodic image.)
                    if ids[j] > ids[i] && bi.overlaps(&boxes[j]) && keep(i, j) {
                        out.push((i, j));
                    }
                }
            }
            return;
        }
        // Grid bounds and cell size, from the id-ordered traversal (order-independent maxima).
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut h_mobile = 0.0_f64;
        let mut h_all = 0.0_f64;
        for &i in order {
            let b = &boxes[i];
            lo = lo.inf(&b.min);
            hi = hi.sup(&b.max);
            h_all = h_all.max(extent(b));
            if sizing[i] {
                h_mobile = h_mobile.max(extent(b));
            }
        }
        let mut h = if h_mobile > 0.0 { h_mobile } else { h_all };
        let span = hi - lo;
        if h.is_nan() || h <= 0.0 || !h.is_finite() {
            h = span.x.max(span.y).max(1.0);
        }
        let max_cells = 4 * n + 64;
        loop {
            let nx = (span.x / h).floor() as usize + 1;
            let ny = (span.y / h).floor() as usize + 1;
            if nx.saturating_mul(ny) <= max_cells {
                self.dims = (nx, ny);
                break;
            }
            h *= 2.0;
        }
        self.cell_size = h;
        let (nx, ny) = self.dims;
        let inv_h = 1.0 / h;
        let cell = |x: f64, y: f64| -> (usize, usize) {
            let cx = (((x - lo.x) * inv_h).floor().max(0.0) as usize).min(nx - 1);
            let cy = (((y - lo.y) * inv_h).floor().max(0.0) as usize).min(ny - 1);
            (cx, cy)
        };
        // Counting sort of (cell, particle) incidences into CSR arrays, particles in id order.
        self.cell_start.clear();
        self.cell_start.resize(nx * ny + 1, 0);
        for &i in order {
            let (x0, y0) = cell(boxes[i].min.x, boxes[i].min.y);
            let (x1, y1) = cell(boxes[i].max.x, boxes[i].max.y);
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    self.cell_start[cy * nx + cx + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_items.clear();
        self.cell_items.resize(self.cell_start[nx * ny], 0);
        let mut fill = self.cell_start.clone();
        for &i in order {
            let (x0, y0) = cell(boxes[i].min.x, boxes[i].min.y);
            let (x1, y1) = cell(boxes[i].max.x, boxes[i].max.y);
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    let c = cy * nx + cx;
                    self.cell_items[fill[c]] = i;
                    fill[c] += 1;
                }
            }
        }
        // Pairs: visit particles in id order, collect larger-id partners, sort them by id.
        for &i in order {
            let bi = boxes[i];
            let (x0, y0) = cell(bi.min.x, bi.min.y);
            let (x1, y1) = cell(bi.max.x, bi.max.y);
            self.scratch.clear();
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    let c = cy * nx + cx;
                    for &j in &self.cell_items[self.cell_start[c]..self.cell_start[c + 1]] {
                        if ids[j] <= ids[i] || !bi.overlaps(&boxes[j]) {
                            continue;
                        }
                        let bj = &boxes[j];
                        let corner = cell(bi.min.x.max(bj.min.x), bi.min.y.max(bj.min.y));
                        if corner == (cx, cy) && keep(i, j) {
                            self.scratch.push(j);
                        }
                    }
                }
            }
            self.scratch.sort_unstable_by_key(|&j| ids[j]);
            out.extend(self.scratch.iter().map(|&j| (i, j)));
        }
    }
}

impl BroadPhase {
    /// Candidate pairs `(i, j, s)` as [`BroadPhase::pairs`] in a domain periodic with
    /// periods `lengths` (m; 0 along a non-periodic axis): box i overlaps box j shifted by
    /// s = (k_x L_x, k_y L_y), k ∈ {−1, 0, 1}, the shift applied to the partner with the
    /// larger id. Sorted by `(ids[i], ids[j])`.
    ///
    /// The periodic images of every box that can reach the hull of all boxes are added to
    /// the cell list with their particle's id (so a particle never pairs with its own
    /// image); of the two reports of a pair through a face (a with b's image, a's image
    /// with b) the one whose lower-id box is the real one is kept. Every box must be
    /// shorter than half the period along a periodic axis: then a pair overlaps through
    /// at most one image, and the output has one entry per pair.
    #[allow(clippy::too_many_arguments)]
    pub fn pairs_periodic(
        &mut self,
        boxes: &[Aabb],
        ids: &[u64],
        order: &[usize],
        sizing: &[bool],
        lengths: Vec2,
        mut keep: impl FnMut(usize, usize) -> bool,
        out: &mut Vec<(usize, usize, Vec2)>,
    ) {
        out.clear();
        let mut plain = std::mem::take(&mut self.pair_buf);
        if lengths.x <= 0.0 && lengths.y <= 0.0 {
            self.pairs(boxes, ids, order, sizing, keep, &mut plain);
            out.extend(plain.iter().map(|&(i, j)| (i, j, Vec2::zeros())));
            self.pair_buf = plain;
            return;
        }
        let n = boxes.len();
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for &i in order {
            lo = lo.inf(&boxes[i].min);
            hi = hi.sup(&boxes[i].max);
        }
        let ks = |l: f64| -> &'static [f64] {
            if l > 0.0 {
                &[-1.0, 0.0, 1.0]
            } else {
                &[0.0]
            }
        };
        // Extended set: the real boxes, then the images (storage index, shift).
        let mut ext_boxes = boxes.to_vec();
        let mut ext_ids = ids.to_vec();
        let mut ext_sizing = sizing.to_vec();
        let mut image: Vec<(usize, Vec2)> = Vec::new();
        let mut ext_order = Vec::with_capacity(n);
        for &i in order {
            ext_order.push(i);
            for &kx in ks(lengths.x) {
                for &ky in ks(lengths.y) {
                    if kx == 0.0 && ky == 0.0 {
                        continue;
                    }
                    let s = Vec2::new(kx * lengths.x, ky * lengths.y);
                    let b = Aabb {
                        min: boxes[i].min + s,
                        max: boxes[i].max + s,
                    };
                    if b.min.x <= hi.x && b.max.x >= lo.x && b.min.y <= hi.y && b.max.y >= lo.y {
                        ext_order.push(n + image.len());
                        image.push((i, s));
                        ext_boxes.push(b);
                        ext_ids.push(ids[i]);
                        ext_sizing.push(sizing[i]);
                    }
                }
            }
        }
        let real = |k: usize| {
            if k < n {
                (k, Vec2::zeros())
            } else {
                image[k - n]
            }
        };
        self.pairs(
            &ext_boxes,
            &ext_ids,
            &ext_order,
            &ext_sizing,
            |a, b| a < n && keep(a, real(b).0),
            &mut plain,
        );
        out.extend(plain.iter().map(|&(a, b)| {
            let (j, s) = real(b);
            (a, j, s)
        }));
        self.pair_buf = plain;
    }
}

/// Brute-force O(N²) reference of [`BroadPhase::pairs`] (for tests): same output.
pub fn brute_force_pairs(boxes: &[Aabb], ids: &[u64]) -> Vec<(usize, usize)> {
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_unstable_by_key(|&i| ids[i]);
    let mut out = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if boxes[i].overlaps(&boxes[j]) {
                out.push((i, j));
            }
        }
    }
    out
}
