//! Separation of two polygons and clipping of a polygon to an axis-aligned box: small
//! helpers of the coupled time loop (which particles can touch within a step; the exact
//! fraction of a lattice cell a particle covers).

use super::Vec2;

fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let l2 = ab.dot(&ab);
    let t = if l2 > 0.0 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

fn orient(a: Vec2, b: Vec2, c: Vec2) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

fn segments_cross(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let (o1, o2) = (orient(a, b, c), orient(a, b, d));
    let (o3, o4) = (orient(c, d, a), orient(c, d, b));
    if o1 == 0.0 && o2 == 0.0 {
        // Collinear: they meet only if their extents overlap.
        let overlap = |p: f64, q: f64, r: f64, s: f64| p.min(q) <= r.max(s) && r.min(s) <= p.max(q);
        return overlap(a.x, b.x, c.x, d.x) && overlap(a.y, b.y, c.y, d.y);
    }
    (o1 * o2 <= 0.0) && (o3 * o4 <= 0.0)
}

fn inside(p: Vec2, poly: &[Vec2]) -> bool {
    let mut c = false;
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y) {
            c = !c;
        }
    }
    c
}

/// Euclidean distance between two simple polygons (world vertices), m; 0 when they touch
/// or overlap (an edge crossing, or one containing a vertex of the other). O(n·m): meant
/// for the few pairs whose bounding boxes are close.
pub fn polygon_gap(a: &[Vec2], b: &[Vec2]) -> f64 {
    let (na, nb) = (a.len(), b.len());
    for i in 0..na {
        let (p, q) = (a[i], a[(i + 1) % na]);
        for j in 0..nb {
            if segments_cross(p, q, b[j], b[(j + 1) % nb]) {
                return 0.0;
            }
        }
    }
    if inside(a[0], b) || inside(b[0], a) {
        return 0.0;
    }
    let mut d = f64::INFINITY;
    for &p in a {
        for j in 0..nb {
            d = d.min(point_segment_distance(p, b[j], b[(j + 1) % nb]));
        }
    }
    for &p in b {
        for i in 0..na {
            d = d.min(point_segment_distance(p, a[i], a[(i + 1) % na]));
        }
    }
    d
}

/// Sutherland–Hodgman step: the part of polygon `poly` on one side of the axis-aligned line
/// `axis` (0: x, 1: y) = `bound` — below it when `below`, above it otherwise — into `out`.
pub fn clip_half_plane(poly: &[Vec2], axis: usize, bound: f64, below: bool, out: &mut Vec<Vec2>) {
    out.clear();
    let n = poly.len();
    let keep = |p: &Vec2| {
        let v = if axis == 0 { p.x } else { p.y };
        if below {
            v <= bound
        } else {
            v >= bound
        }
    };
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        let (ka, kb) = (keep(&a), keep(&b));
        if ka {
            out.push(a);
        }
        if ka != kb {
            let (va, vb) = if axis == 0 { (a.x, b.x) } else { (a.y, b.y) };
            let t = (bound - va) / (vb - va);
            let mut c = a + (b - a) * t;
            if axis == 0 {
                c.x = bound;
            } else {
                c.y = bound;
            }
            out.push(c);
        }
    }
}

/// Signed area of a polygon (shoelace; CCW positive), m².
pub fn shoelace_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    let mut s = 0.0;
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        s += a.x * b.y - b.x * a.y;
    }
    0.5 * s
}

/// Area of the part of a simple polygon (any orientation handled as given: CCW gives a
/// positive area) inside the box [x0, x1] × [y0, y1], by Sutherland–Hodgman clipping against
/// the box's four half-planes (y first, then x). Exact for concave polygons too: the clip
/// window is convex, so the degenerate edges the clipping may leave enclose no area. `buf`
/// and `tmp` are scratch vectors.
pub fn clipped_area_in_box(
    poly: &[Vec2],
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    buf: &mut Vec<Vec2>,
    tmp: &mut Vec<Vec2>,
) -> f64 {
    clip_half_plane(poly, 1, y0, false, tmp);
    clip_half_plane(tmp, 1, y1, true, buf);
    clip_half_plane(buf, 0, x0, false, tmp);
    clip_half_plane(tmp, 0, x1, true, buf);
    shoelace_area(buf)
}

/// The exact area of a simple polygon `poly` (CCW, any shape, lattice units: cell (i, j)
/// is [i, i + 1] × [j, j + 1]) in every cell of the block of columns `i0 .. i0 + ncols`
/// and rows `j0 .. j0 + nrows`, into `out` (row-major, `nrows × ncols`, overwritten). The
/// polygon may extend beyond the block on any side. A row's values do not depend on how
/// far down the block reaches (the sums run from the top row down), so blocks with the
/// same top give the same bits in the rows they share. One pass over the edges, then
/// one over the block.
///
/// By Green's theorem the area of the polygon inside cell (i, j) is
/// −∮ g_j(y) dx over the polygon's boundary within column i, g_j(y) = clamp(y − j, 0, 1):
/// the column's vertical sides add nothing. A straight piece of an edge within a column
/// adds to each row it crosses the exact integral of the clamped linear function, and
/// −Δx to every row wholly below it; the latter are summed from the top row down. The
/// same "signed area and cover" accumulation as anti-aliased font rasterisers (e.g.
/// R. Levien, font-rs, 2016), written here by hand because the lattice needs f64 areas
/// of a block of cells, not an 8-bit image. Cost: the cells the boundary crosses plus the
/// block, against two clippings and a pass over the strip per row before.
pub fn cell_areas(poly: &[Vec2], i0: f64, j0: f64, ncols: usize, nrows: usize, out: &mut [f64]) {
    cell_areas_in(poly, i0, j0, ncols, nrows, out, &mut Vec::new());
}

/// [`cell_areas`] with its buffers in `scratch` (resized as needed, contents ignored): the
/// inside sums call it for hundreds of particles per step, and the two allocations per call
/// were 9–11 % of that pass (500-polygon case, falling). The same bits.
pub fn cell_areas_in(
    poly: &[Vec2],
    i0: f64,
    j0: f64,
    ncols: usize,
    nrows: usize,
    out: &mut [f64],
    scratch: &mut Vec<f64>,
) {
    assert_eq!(
        out.len(),
        ncols * nrows,
        "cell_areas: out must be nrows × ncols"
    );
    out.fill(0.0);
    if ncols == 0 || nrows == 0 {
        return;
    }
    // `below[r·ncols + c]`: what every row ≤ r of column c gets from pieces above it,
    // then the running sums per column.
    scratch.clear();
    scratch.resize(ncols * (nrows + 1), 0.0);
    let (below, run) = scratch.split_at_mut(ncols * nrows);
    let (cols, rows) = (ncols as f64, nrows as f64);
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[if k + 1 == n { 0 } else { k + 1 }]);
        if a.x == b.x {
            continue;
        }
        let slope = (b.y - a.y) / (b.x - a.x);
        let sign = if b.x > a.x { -1.0 } else { 1.0 };
        let (lo, hi) = (a.x.min(b.x) - i0, a.x.max(b.x) - i0);
        let last = hi.ceil().min(cols);
        let mut c = lo.floor().max(0.0);
        let y_at = |x: f64| a.y + (x + i0 - a.x) * slope - j0;
        while c < last {
            let (l, r) = (lo.max(c), hi.min(c + 1.0));
            let w = r - l;
            if w > 0.0 {
                let ci = c as usize;
                let (yl, yr) = (y_at(l), y_at(r));
                let (ymin, ymax) = (yl.min(yr), yl.max(yr));
                // Rows crossed: the exact integral of clamp(y − j, 0, 1) over [l, r].
                let first = ymin.floor().max(0.0);
                let top = ymax.floor().min(rows - 1.0);
                let mut j = first;
                while j <= top {
                    let (t0, t1) = (ymin - j, ymax - j);
                    let v = if t1 <= 0.0 {
                        0.0
                    } else if t0 >= 1.0 {
                        w
                    } else if t1 == t0 {
                        w * t0
                    } else {
                        // Fractions of the piece below 0, within [0, 1] and above 1 in t.
                        let (p, q) = (t0.max(0.0), t1.min(1.0));
                        let span = t1 - t0;
                        w * ((t1 - q) + 0.5 * (q - p) * (p + q)) / span
                    };
                    out[j as usize * ncols + ci] += sign * v;
                    j += 1.0;
                }
                // Rows wholly below the piece: −Δx each.
                if first >= 1.0 {
                    let rb = (first - 1.0).min(rows - 1.0) as usize;
                    below[rb * ncols + ci] += sign * w;
                }
            }
            c += 1.0;
        }
    }
    for r in (0..nrows).rev() {
        let (o, bl) = (
            &mut out[r * ncols..(r + 1) * ncols],
            &below[r * ncols..(r + 1) * ncols],
        );
        for ((o, b), s) in o.iter_mut().zip(bl).zip(run.iter_mut()) {
            *s += b;
            *o += *s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A concave 16-point star in lattice units, straddling many cells.
    fn star() -> Vec<Vec2> {
        (0..16)
            .map(|k| {
                let t = k as f64 * std::f64::consts::PI / 8.0 + 0.1;
                let r = if k % 2 == 0 { 4.3 } else { 1.7 };
                Vec2::new(10.37 + r * t.cos(), 7.61 + r * t.sin())
            })
            .collect()
    }

    #[test]
    fn cell_areas_match_clipping_per_cell_for_a_concave_polygon() {
        // Reference: Sutherland–Hodgman clipping of the star to each cell (exact up to
        // round-off); block 12 × 11 from (4, 2) holds the whole star.
        let star = star();
        let (ncols, nrows) = (12, 11);
        let mut got = vec![f64::NAN; ncols * nrows];
        cell_areas(&star, 4.0, 2.0, ncols, nrows, &mut got);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for r in 0..nrows {
            for c in 0..ncols {
                let (x, y) = (4.0 + c as f64, 2.0 + r as f64);
                let want = clipped_area_in_box(&star, x, y, x + 1.0, y + 1.0, &mut a, &mut b);
                let v = got[r * ncols + c];
                assert!((v - want).abs() < 1e-12, "cell ({x}, {y}): {v} vs {want}");
            }
        }
        let total: f64 = got.iter().sum();
        assert!((total - shoelace_area(&star)).abs() < 1e-11);
    }

    #[test]
    fn cell_areas_of_a_block_cut_below_and_above_the_polygon() {
        // The rows of a block starting higher up are the same bits as the full block's
        // (what makes the inside sums independent of the slab split); a block whose top
        // lies below the polygon's gets the covered columns' full cells right.
        let star = star();
        let ncols = 12;
        let mut full = vec![0.0; ncols * 11];
        cell_areas(&star, 4.0, 2.0, ncols, 11, &mut full);
        let mut upper = vec![0.0; ncols * 6];
        cell_areas(&star, 4.0, 7.0, ncols, 6, &mut upper);
        assert_eq!(&full[5 * ncols..], &upper[..], "same top, same bits");
        let mut lower = vec![0.0; ncols * 4];
        cell_areas(&star, 4.0, 2.0, ncols, 4, &mut lower);
        for (k, (l, f)) in lower.iter().zip(&full[..4 * ncols]).enumerate() {
            assert!((l - f).abs() < 1e-12, "cell {k}: {l} vs {f}");
        }
    }

    #[test]
    fn cell_areas_with_a_reused_scratch_give_the_same_bits() {
        // The inside sums keep one scratch buffer from block to block: whatever a larger
        // or smaller block left in it must not leak into the next block's areas.
        let star = star();
        let mut scratch = vec![f64::NAN; 7];
        for (ncols, nrows, j0) in [(12, 11, 2.0), (5, 3, 4.0), (14, 12, 1.0), (12, 6, 7.0)] {
            let mut want = vec![0.0; ncols * nrows];
            cell_areas(&star, 4.0, j0, ncols, nrows, &mut want);
            let mut got = vec![f64::NAN; ncols * nrows];
            cell_areas_in(&star, 4.0, j0, ncols, nrows, &mut got, &mut scratch);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got),
                bits(&want),
                "block {ncols} × {nrows} from row {j0}"
            );
            scratch.iter_mut().for_each(|v| *v = f64::NAN);
        }
    }

    fn square(c: Vec2, r: f64) -> Vec<Vec2> {
        vec![
            c + Vec2::new(-r, -r),
            c + Vec2::new(r, -r),
            c + Vec2::new(r, r),
            c + Vec2::new(-r, r),
        ]
    }

    #[test]
    fn gap_of_separated_touching_and_crossing_polygons() {
        let a = square(Vec2::new(0.0, 0.0), 1.0);
        assert!((polygon_gap(&a, &square(Vec2::new(3.5, 0.0), 1.0)) - 1.5).abs() < 1e-12);
        assert_eq!(polygon_gap(&a, &square(Vec2::new(1.5, 0.3), 1.0)), 0.0);
        // A plus sign: no vertex of one inside the other, but the edges cross.
        let h = vec![
            Vec2::new(-3.0, -0.2),
            Vec2::new(3.0, -0.2),
            Vec2::new(3.0, 0.2),
            Vec2::new(-3.0, 0.2),
        ];
        let v: Vec<Vec2> = h.iter().map(|p| Vec2::new(-p.y, p.x)).collect();
        assert_eq!(polygon_gap(&h, &v), 0.0);
        // Contained.
        assert_eq!(polygon_gap(&a, &square(Vec2::new(0.1, 0.0), 0.2)), 0.0);
    }

    #[test]
    fn clipped_area_matches_exact_values_for_a_concave_polygon() {
        // An L-shape of area 3 (unit squares at (0,0), (1,0), (0,1)).
        let l = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 2.0),
            Vec2::new(0.0, 2.0),
        ];
        let (mut b, mut t) = (Vec::new(), Vec::new());
        let full = clipped_area_in_box(&l, -1.0, -1.0, 3.0, 3.0, &mut b, &mut t);
        assert!((full - 3.0).abs() < 1e-14);
        // The box over the notch [1, 2] × [1, 2] holds nothing; a box straddling it half.
        assert!(clipped_area_in_box(&l, 1.0, 1.0, 2.0, 2.0, &mut b, &mut t).abs() < 1e-14);
        let half = clipped_area_in_box(&l, 0.5, 0.5, 1.5, 1.5, &mut b, &mut t);
        assert!((half - 0.75).abs() < 1e-14, "{half}");
    }
}
