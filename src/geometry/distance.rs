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

/// The area of `poly` (a polygon already clipped to a row strip, CCW positive) in each unit
/// column [x0 + k, x0 + k + 1), k = 0..out.len(), added to `out`: the cut-cell fractions
/// of one lattice row in lattice units, in one pass over the edges.
///
/// The area of the part of a closed curve's interior between two verticals is
/// −∮ (y − y_ref) dx over the curve's part between them (the vertical pieces of that
/// part's boundary add nothing to ∮ y dx): each edge adds −Δx · (y at the middle of its
/// piece − y_ref) to every column its x-range crosses. Cost: the columns the edges
/// span (≈ twice the row's width) instead of two clippings per cut cell (the same
/// areas up to round-off; the test compares with that clipping). `y_ref` (the strip's lower
/// edge) keeps the terms small: a column fully inside a strip of height 1 gets exactly 1.
pub fn column_areas(poly: &[Vec2], y_ref: f64, x0: f64, out: &mut [f64]) {
    let n = poly.len();
    let cols = out.len() as f64;
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        if a.x == b.x {
            continue;
        }
        let slope = (b.y - a.y) / (b.x - a.x);
        let sign = if b.x > a.x { -1.0 } else { 1.0 };
        let (lo, hi) = (a.x.min(b.x) - x0, a.x.max(b.x) - x0);
        let first = lo.floor().max(0.0);
        let last = hi.ceil().min(cols);
        let mut c = first;
        while c < last {
            let (l, r) = (lo.max(c), hi.min(c + 1.0));
            if r > l {
                let xm = 0.5 * (l + r) + x0;
                let ym = a.y + (xm - a.x) * slope - y_ref;
                out[c as usize] += sign * (r - l) * ym;
            }
            c += 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_areas_match_clipping_per_cell_for_a_concave_polygon() {
        // A concave star, in lattice units, straddling several rows and columns.
        let star: Vec<Vec2> = (0..16)
            .map(|k| {
                let t = k as f64 * std::f64::consts::PI / 8.0 + 0.1;
                let r = if k % 2 == 0 { 4.3 } else { 1.7 };
                Vec2::new(10.37 + r * t.cos(), 7.61 + r * t.sin())
            })
            .collect();
        let (mut a, mut b, mut strip) = (Vec::new(), Vec::new(), Vec::new());
        let mut total = 0.0;
        for j in 2..13 {
            let y = j as f64;
            clip_half_plane(&star, 1, y, false, &mut a);
            clip_half_plane(&a, 1, y + 1.0, true, &mut strip);
            let mut cols = vec![0.0; 12];
            column_areas(&strip, y, 4.0, &mut cols);
            for (k, got) in cols.iter().enumerate() {
                let x = 4.0 + k as f64;
                // The reference: the star clipped to the cell.
                let want = clipped_area_in_box(&star, x, y, x + 1.0, y + 1.0, &mut a, &mut b);
                assert!(
                    (got - want).abs() < 1e-13,
                    "row {j} col {x}: {got} vs {want}"
                );
                if want > 1.0 - 1e-12 {
                    assert_eq!(*got, 1.0, "an inside cell is exactly covered");
                }
            }
            total += cols.iter().sum::<f64>();
        }
        assert!((total - shoelace_area(&star)).abs() < 1e-11);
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
