//! Overlap regions of two polygons (or of a polygon and a wall half-plane) and the area
//! derivatives the energy-conserving contact model needs (Feng & Owen 2004; Feng 2021; paper
//! §2.1, Eqs. 1–7).
//!
//! # The mathematics
//!
//! Let A be the area of one connected overlap region of polygons a and b. Translating a by
//! dx moves its boundary; by Reynolds' transport theorem only the arcs of ∂a that lie inside b
//! change the overlap, and
//!
//! ∂A/∂x_a = ∫_{∂a ∩ b} n ds,
//!
//! n the outward unit normal of a. For one such arc from its entry point g to its exit point h
//! (counter-clockwise along a) the integral equals the chord g → h rotated by −90°:
//! (y_h − y_g, −(x_h − x_g)), the paper's Eq. 4. A region whose boundary enters and leaves b
//! several times sums over its arcs. Vertex–edge, edge–edge and vertex–vertex contacts are all
//! the same formula. Rotating a about the origin moves each boundary point with velocity ẑ × r,
//! so ∂A/∂θ_a|_origin = ∫_{∂a ∩ b} (ẑ × r)·n ds; since div(ẑ × r) = 0 the flux through an arc
//! equals the flux through its chord, m_k × rot(h_k − g_k) with m_k the chord midpoint. Those
//! are [`OverlapRegion::grad`] and [`OverlapRegion::moment`]. Moving b instead gives the
//! opposite derivatives (moving both together leaves A unchanged).
//!
//! # The clipper
//!
//! Both polygons may be concave; their intersection then has several disjoint regions, each
//! reported separately (each is its own contact). Boundary crossings are found with
//! O(n·m) edge tests behind bounding-box rejects; every decision uses exact `orient2d`, and
//! exact degeneracies (vertex on edge, collinear or identical edges, shared vertices, touching)
//! are resolved by simulation of simplicity: one polygon of the pair is symbolically translated
//! by (ε, ε²) (see `predicates`). The pair is put in a canonical order first (lexicographic on
//! the vertex arrays), so the result does not depend on the argument order: area(a, b) and
//! area(b, a) are bit-identical and the gradients exact negatives. The crossings are linked
//! Weiler–Atherton style (along a from an entry to the next exit, then along b to the next
//! entry, …) into closed loops, one per region.
//!
//! # Special cases (what the contact law should do)
//!
//! * **No boundary crossing, one polygon inside the other** (deep penetration, or a particle
//!   fully embedded in a wall): one region, area = the inner polygon's area, `grad = 0`,
//!   `moment = 0`, `crossings` empty, contact point = its centroid. The area is not
//!   differentiable in any useful sense there; the potential gives no restoring force. The
//!   contact law must treat this as an error state (time step or stiffness too large) or keep
//!   the last valid normal from the contact history; it must not divide by |grad|.
//! * **Crossings whose chords cancel** (a bar through a block, antiparallel chords):
//!   grad = 0 but `moment` may be non-zero, a pure couple; the contact point is then the
//!   centroid. The torque must come from [`OverlapRegion::d_area_d_theta_a`] (M = −φ'(A)·∂A/∂θ,
//!   Eq. 2), never from force × lever arm; a law that only uses the normal force is blind to it.
//! * **Bit-identical vertex arrays**: treated like containment (grad = 0): the area is
//!   maximal there, so 0 is the only direction-free derivative.
//! * **Touching without area** (shared edge or vertex, no interior overlap): no region.
//!   Regions whose area is below 1e-14 of the smaller polygon's squared bounding-box diagonal
//!   (rounding noise) are dropped.
//! * Exactly degenerate placements that are not the above (e.g. identical shapes with a
//!   different first vertex, flat-on-flat with equal edges) get the one-sided derivative of
//!   the perturbed arrangement; the area itself is unaffected by the perturbation.
//!
//! Input vertex slices are world coordinates (m) of simple polygons; either orientation is
//! accepted. Non-finite input or fewer than 3 vertices yields no region (never NaN, never a
//! panic).

use super::predicates::{
    cross, orient, point_in_polygon_perturbed, rot_cw, side_of_perturbed, side_wrt_perturbed,
};
use super::Vec2;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::cmp::Ordering;

/// One connected region of overlap between polygon `a` and polygon (or wall) `b`, in world
/// coordinates. Derivatives are those of the region's area; see the module documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OverlapRegion {
    /// Overlap area A of the region, m² (per unit depth: m²/1).
    pub area: f64,
    /// ∂A/∂x_a (m): derivative of the area with respect to translating polygon a; for b it is
    /// −grad. Σ over the region's chords g_k → h_k of (y_h − y_g, −(x_h − x_g)), paper Eq. 4.
    /// Its length is the contact width d (Eq. 5) and −grad/d the normal n of Eq. 6.
    pub grad: Vec2,
    /// Σ_k m_k × rot(h_k − g_k) (m², z-component, about the world ORIGIN): ∂A/∂θ_a for a
    /// rotation of a about the origin. About a's centroid c_a: ∂A/∂θ_a = moment − c_a × grad;
    /// for b: ∂A/∂θ_b = −(moment − c_b × grad). Prefer [`OverlapRegion::d_area_d_theta_a`].
    pub moment: f64,
    /// Contact point (m): the midpoint of gh when the region has two crossings (paper §2.1);
    /// otherwise the point of the line of action {m : m × grad = moment} nearest to the region
    /// centroid; the centroid when grad = 0.
    pub contact_point: Vec2,
    /// Boundary intersection points (m) in pairs (g_k, h_k) = (entry, exit) of a's boundary into
    /// b, counter-clockwise along a, in the order the region's boundary visits them. Empty when
    /// one polygon lies inside the other.
    pub crossings: Vec<Vec2>,
    /// Area centroid of the region (m).
    pub centroid: Vec2,
}

impl OverlapRegion {
    /// Contact width d = |∂A/∂x_a| (m), paper Eq. 4–5.
    #[inline]
    pub fn width(&self) -> f64 {
        self.grad.norm()
    }

    /// Unit normal n = −grad/|grad| (paper Eq. 6): the direction of the normal force on a,
    /// pointing from b towards a. `None` when grad = 0 (containment).
    pub fn normal(&self) -> Option<Vec2> {
        let d = self.width();
        if d > 0.0 && d.is_finite() {
            Some(-self.grad / d)
        } else {
            None
        }
    }

    /// Unit tangent t = (h − g)/d (paper Eq. 7), n rotated by −90°. `None` when grad = 0.
    pub fn tangent(&self) -> Option<Vec2> {
        self.normal().map(|n| Vec2::new(n.y, -n.x))
    }

    /// ∂A/∂θ_a (m²) for a rotation of a about its centroid `centroid_a` (m), computed from the
    /// crossings as Σ_k (m_k − c_a) × rot(h_k − g_k), which is more accurate far from the
    /// origin than `moment − c_a × grad`. The contact moment is M = −φ'(A)·this (paper Eq. 2).
    pub fn d_area_d_theta_a(&self, centroid_a: Vec2) -> f64 {
        self.crossings
            .chunks_exact(2)
            .map(|c| {
                let m = 0.5 * (c[0] + c[1]) - centroid_a;
                cross(m, rot_cw(c[1] - c[0]))
            })
            .sum()
    }

    /// ∂A/∂θ_b (m²) for a rotation of b about its centroid `centroid_b` (m): −Σ_k (m_k − c_b)
    /// × rot(h_k − g_k).
    pub fn d_area_d_theta_b(&self, centroid_b: Vec2) -> f64 {
        -self.d_area_d_theta_a(centroid_b)
    }
}

/// One transversal crossing of an edge of P with an edge of Q (local coordinates).
#[derive(Debug, Clone, Copy)]
struct Crossing {
    /// Edge of P (from P[i] to P[i+1]).
    i: u32,
    /// Edge of Q.
    j: u32,
    /// Parameter along the P edge, [0, 1].
    ta: f64,
    /// Parameter along the Q edge, [0, 1].
    tb: f64,
    /// Position (local coordinates).
    point: Vec2,
    /// P enters Q here (going counter-clockwise along P).
    entry: bool,
    visited: bool,
    /// Position of this crossing in the order along Q.
    qpos: u32,
}

/// Reusable work space for [`polygon_overlaps_into`] / [`halfplane_overlaps_into`]: keeps the
/// buffers' capacity between calls so the narrow phase allocates nothing in steady state.
/// One per thread.
#[derive(Clone, Debug, Default)]
pub struct OverlapScratch {
    p: Vec<Vec2>,
    q: Vec<Vec2>,
    cr: Vec<Crossing>,
    qorder: Vec<u32>,
    spare: Vec<Vec<Vec2>>,
    /// Side of each P vertex with respect to the wall line ([`clip_wall`]).
    side: Vec<(i8, f64)>,
    /// Q edges meeting the overlap of the boxes, with their boxes ([`clip`]).
    qedges: Vec<(u32, Vec2, Vec2)>,
}

impl OverlapScratch {
    /// Empty scratch space.
    pub fn new() -> Self {
        Self::default()
    }

    fn recycle(&mut self, out: &mut Vec<OverlapRegion>) {
        for r in out.drain(..) {
            let mut c = r.crossings;
            c.clear();
            self.spare.push(c);
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<OverlapScratch> = RefCell::new(OverlapScratch::new());
}

/// All overlap regions of the simple polygons `a_world` and `b_world` (world vertices, m),
/// with the derivatives of each region's area with respect to a's motion (b's are the
/// negatives). Convenience wrapper of [`polygon_overlaps_into`] with a thread-local scratch.
pub fn polygon_overlaps(a_world: &[Vec2], b_world: &[Vec2]) -> Vec<OverlapRegion> {
    let mut out = Vec::new();
    SCRATCH.with(|s| match s.try_borrow_mut() {
        Ok(mut s) => polygon_overlaps_into(a_world, b_world, &mut s, &mut out),
        Err(_) => polygon_overlaps_into(a_world, b_world, &mut OverlapScratch::new(), &mut out),
    });
    out
}

/// All overlap regions of a polygon `a_world` (world vertices, m) with the solid half-plane
/// {x : (x − point)·n ≤ 0} of a wall, `point` on its boundary line and `outward_normal` n the
/// outward normal of the solid (pointing into the fluid; need not be unit length). A concave
/// polygon can cut the half-plane in several regions. `grad` is ∂A/∂x_a; the wall is b.
pub fn halfplane_overlaps(
    a_world: &[Vec2],
    point: Vec2,
    outward_normal: Vec2,
) -> Vec<OverlapRegion> {
    let mut out = Vec::new();
    SCRATCH.with(|s| match s.try_borrow_mut() {
        Ok(mut s) => halfplane_overlaps_into(a_world, point, outward_normal, &mut s, &mut out),
        Err(_) => halfplane_overlaps_into(
            a_world,
            point,
            outward_normal,
            &mut OverlapScratch::new(),
            &mut out,
        ),
    });
    out
}

/// Bounding box of a slice; `None` if empty or any coordinate is non-finite.
///
/// Compare-selects instead of `f64::min`/`max`, whose NaN fix-ups doubled the latency of
/// the four chains (NaN is excluded here anyway). The same box up to the sign of a zero
/// bound where +0 and −0 tie, which no comparison sees; the one caller that uses the box's
/// values, [`halfplane_overlaps_into`] (its centre), gets local coordinates whose first
/// vertex is +0 and −0 only from a vertex at exactly −0 with the origin at +0.
#[inline]
fn finite_bbox(v: &[Vec2]) -> Option<(Vec2, Vec2)> {
    let first = v.first()?;
    let (mut lo, mut hi) = (*first, *first);
    let mut finite = true;
    for p in v {
        finite &= p.x.is_finite() & p.y.is_finite();
        (lo, hi) = (select_min(lo, *p), select_max(hi, *p));
    }
    finite.then_some((lo, hi))
}

/// Component-wise minimum by compare-select (the first operand on ties and NaN).
#[inline]
fn select_min(a: Vec2, b: Vec2) -> Vec2 {
    Vec2::new(
        if b.x < a.x { b.x } else { a.x },
        if b.y < a.y { b.y } else { a.y },
    )
}

/// Component-wise maximum by compare-select (the first operand on ties and NaN).
#[inline]
fn select_max(a: Vec2, b: Vec2) -> Vec2 {
    Vec2::new(
        if b.x > a.x { b.x } else { a.x },
        if b.y > a.y { b.y } else { a.y },
    )
}

/// Canonical order of a pair: by length, then lexicographically by coordinates.
fn canonical_cmp(a: &[Vec2], b: &[Vec2]) -> Ordering {
    match a.len().cmp(&b.len()) {
        Ordering::Equal => {}
        o => return o,
    }
    for (p, q) in a.iter().zip(b) {
        match p.x.total_cmp(&q.x) {
            Ordering::Equal => {}
            o => return o,
        }
        match p.y.total_cmp(&q.y) {
            Ordering::Equal => {}
            o => return o,
        }
    }
    Ordering::Equal
}

/// Copies `src − origin` into `dst`, counter-clockwise (reversing a clockwise input);
/// `Orientation::Ccw` trusts the caller and skips the test (debug builds still check it).
fn load_local(src: &[Vec2], origin: Vec2, dst: &mut Vec<Vec2>, known: Orientation) {
    dst.clear();
    dst.extend(src.iter().map(|p| p - origin));
    if known == Orientation::Ccw {
        debug_assert!(
            super::shoelace_area(dst) > 0.0,
            "polygon declared counter-clockwise is not"
        );
        return;
    }
    if super::shoelace_area(dst) < 0.0 {
        dst.reverse();
    }
}

/// What a caller knows of its polygons' vertex order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Orientation {
    /// Either order: tested (the shoelace sum) and reversed when clockwise.
    Any,
    /// Counter-clockwise with positive area.
    Ccw,
}

/// [`polygon_overlaps`] writing into `out` (cleared first) with a reusable scratch space.
pub fn polygon_overlaps_into(
    a_world: &[Vec2],
    b_world: &[Vec2],
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    polygon_clip(a_world, b_world, scratch, out, Orientation::Any);
}

/// [`polygon_overlaps_into`] for polygons known to be counter-clockwise with positive area,
/// as [`crate::dem::Particle::world_vertices`] always are (a rotation and a translation of
/// the validated, counter-clockwise body frame): skips the orientation test, whose serial
/// shoelace sums were a fifth of a pair's time. The same result whenever that holds
/// (debug builds check it).
pub fn polygon_overlaps_ccw_into(
    a_world: &[Vec2],
    b_world: &[Vec2],
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    polygon_clip(a_world, b_world, scratch, out, Orientation::Ccw);
}

fn polygon_clip(
    a_world: &[Vec2],
    b_world: &[Vec2],
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
    known: Orientation,
) {
    scratch.recycle(out);
    if a_world.len() < 3 || b_world.len() < 3 {
        return;
    }
    let (Some((alo, ahi)), Some((blo, bhi))) = (finite_bbox(a_world), finite_bbox(b_world)) else {
        return;
    };
    if ahi.x < blo.x || bhi.x < alo.x || ahi.y < blo.y || bhi.y < alo.y {
        return;
    }
    let order = canonical_cmp(a_world, b_world);
    let (pw, qw, swapped) = match order {
        Ordering::Greater => (b_world, a_world, true),
        _ => (a_world, b_world, false),
    };
    let origin = pw[0];
    let mut p = std::mem::take(&mut scratch.p);
    let mut q = std::mem::take(&mut scratch.q);
    load_local(pw, origin, &mut p, known);
    load_local(qw, origin, &mut q, known);
    if order == Ordering::Equal {
        let noise = NOISE_AREA * diag2(&p);
        push_whole(&p, origin, noise, scratch, out);
    } else {
        clip(&p, &q, origin, swapped, scratch, out);
    }
    scratch.p = p;
    scratch.q = q;
}

/// [`halfplane_overlaps`] writing into `out` (cleared first) with a reusable scratch space.
pub fn halfplane_overlaps_into(
    a_world: &[Vec2],
    point: Vec2,
    outward_normal: Vec2,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    halfplane_clip(
        a_world,
        point,
        outward_normal,
        scratch,
        out,
        false,
        Orientation::Any,
    );
}

/// [`halfplane_overlaps_into`] for a polygon known to be counter-clockwise with positive
/// area (see [`polygon_overlaps_ccw_into`]).
pub fn halfplane_overlaps_ccw_into(
    a_world: &[Vec2],
    point: Vec2,
    outward_normal: Vec2,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    halfplane_clip(
        a_world,
        point,
        outward_normal,
        scratch,
        out,
        false,
        Orientation::Ccw,
    );
}

/// [`halfplane_overlaps_into`], with the general clipper instead of [`clip_wall`] when
/// `general` (the reference of the property test).
fn halfplane_clip(
    a_world: &[Vec2],
    point: Vec2,
    outward_normal: Vec2,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
    general: bool,
    known: Orientation,
) {
    scratch.recycle(out);
    if a_world.len() < 3 {
        return;
    }
    let Some((_, _)) = finite_bbox(a_world) else {
        return;
    };
    let nn = outward_normal.norm();
    if !(nn > 0.0 && nn.is_finite() && point.x.is_finite() && point.y.is_finite()) {
        return;
    }
    let n = outward_normal / nn;
    // Quick reject: every vertex strictly on the fluid side.
    if a_world.iter().all(|v| (v - point).dot(&n) > 0.0) {
        return;
    }
    let origin = a_world[0];
    let mut p = std::mem::take(&mut scratch.p);
    let mut q = std::mem::take(&mut scratch.q);
    load_local(a_world, origin, &mut p, known);
    // The wall as a large rectangle: one side on the wall line near the polygon, the rest far
    // beyond the polygon inside the solid. Counter-clockwise: along t = (−n_y, n_x) on the
    // wall line the solid (−n side) is on the left.
    let t = Vec2::new(-n.y, n.x);
    let (lo, hi) = finite_bbox(&p).unwrap_or((Vec2::zeros(), Vec2::zeros()));
    let centre = 0.5 * (lo + hi);
    let wall = point - origin;
    let foot = centre - n * (centre - wall).dot(&n);
    // max |v − foot| from one square root: √ is monotone and correctly rounded, so this is
    // the same bits as the largest of the per-vertex norms (and half this function's time).
    // The compare-select max is f64::max here (no NaN is larger, squares are never −0)
    // without its NaN fix-ups, which doubled the latency of the chain.
    let r = p
        .iter()
        .map(|v| (v - foot).norm_squared())
        .fold(0.0, |m, d| if d > m { d } else { m })
        .sqrt();
    let l = 2.0 * r + 1.0e-300_f64.max(r * 1e-3);
    q.clear();
    q.extend_from_slice(&[
        foot - t * l,
        foot + t * l,
        foot + t * l - n * (2.0 * l),
        foot - t * l - n * (2.0 * l),
    ]);
    if general {
        clip(&p, &q, origin, false, scratch, out);
    } else {
        clip_wall(&p, &q, origin, scratch, out);
    }
    scratch.p = p;
    scratch.q = q;
}

/// Shoelace/centroid accumulator relative to a reference point.
struct LoopAcc {
    r: Vec2,
    prev: Vec2,
    a2: f64,
    c6: Vec2,
}

impl LoopAcc {
    fn new(start: Vec2) -> Self {
        LoopAcc {
            r: start,
            prev: Vec2::zeros(),
            a2: 0.0,
            c6: Vec2::zeros(),
        }
    }
    #[inline]
    fn add(&mut self, p: Vec2) {
        let d = p - self.r;
        let c = cross(self.prev, d);
        self.a2 += c;
        self.c6 += (self.prev + d) * c;
        self.prev = d;
    }
    /// Closes the loop; returns (area, centroid).
    fn finish(mut self) -> (f64, Vec2) {
        let r = self.r;
        self.add(r);
        let area = 0.5 * self.a2;
        let c = if self.a2 != 0.0 {
            r + self.c6 / (3.0 * self.a2)
        } else {
            r
        };
        (area, c)
    }
}

/// Regions smaller than this fraction of the smaller polygon's squared bounding-box diagonal
/// are rounding noise (crossing points carry absolute errors of order 1e-16 of the polygon
/// size) and are dropped: touching without area gives no region.
const NOISE_AREA: f64 = 1e-14;

/// Squared bounding-box diagonal of a vertex slice (m²).
#[inline]
fn diag2(v: &[Vec2]) -> f64 {
    let (lo, hi) = bbox_local(v);
    (hi - lo).norm_squared()
}

/// The whole of polygon `v` (local coordinates) as one grad-free region.
fn push_whole(
    v: &[Vec2],
    origin: Vec2,
    noise: f64,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    let mut acc = LoopAcc::new(v[0]);
    for &p in &v[1..] {
        acc.add(p);
    }
    let (area, c) = acc.finish();
    if area.partial_cmp(&noise) != Some(Ordering::Greater) {
        return;
    }
    let crossings = scratch.spare.pop().unwrap_or_default();
    out.push(OverlapRegion {
        area,
        grad: Vec2::zeros(),
        moment: 0.0,
        contact_point: c + origin,
        crossings,
        centroid: c + origin,
    });
}

/// Whether crossing `c1` precedes `c2` along their common P edge (`c1.i == c2.i`).
#[inline]
fn before_on_p(c1: &Crossing, c2: &Crossing, p: &[Vec2], q: &[Vec2]) -> bool {
    let m = q.len() as u32;
    let i = c1.i as usize;
    // Adjacent Q edges sharing a vertex v: exact order from the wedge orientation.
    let (first, second, flip) = if c2.j == (c1.j + 1) % m {
        (c1, c2, false)
    } else if c1.j == (c2.j + 1) % m {
        (c2, c1, true)
    } else {
        return c1.ta < c2.ta || (c1.ta == c2.ta && c1.j < c2.j);
    };
    let v = q[second.j as usize];
    let before = q[first.j as usize];
    let after = q[((second.j + 1) % m) as usize];
    let (s, _) = side_of_perturbed(p[i], p[(i + 1) % p.len()], v);
    let o = orient(v, before, after);
    if o == 0.0 {
        return c1.ta < c2.ta || (c1.ta == c2.ta && c1.j < c2.j);
    }
    let first_is_before = (s > 0) == (o > 0.0);
    first_is_before != flip
}

/// Whether crossing `c1` precedes `c2` along their common Q edge (`c1.j == c2.j`).
#[inline]
fn before_on_q(c1: &Crossing, c2: &Crossing, p: &[Vec2], q: &[Vec2]) -> bool {
    let n = p.len() as u32;
    let j = c1.j as usize;
    let (first, second, flip) = if c2.i == (c1.i + 1) % n {
        (c1, c2, false)
    } else if c1.i == (c2.i + 1) % n {
        (c2, c1, true)
    } else {
        return c1.tb < c2.tb || (c1.tb == c2.tb && c1.i < c2.i);
    };
    let w = p[second.i as usize];
    let before = p[first.i as usize];
    let after = p[((second.i + 1) % n) as usize];
    let (s, _) = side_wrt_perturbed(q[j], q[(j + 1) % q.len()], w);
    let o = orient(w, before, after);
    if o == 0.0 {
        return c1.tb < c2.tb || (c1.tb == c2.tb && c1.i < c2.i);
    }
    let first_is_before = (s > 0) == (o > 0.0);
    first_is_before != flip
}

/// Core clipper on local coordinates (both counter-clockwise); Q is the perturbed polygon.
/// Regions are reported from a's point of view: if `swapped`, a is Q.
///
/// Only the edges whose boxes meet the overlap O of the two polygons' boxes are tested
/// against each other: a crossing point lies on both edges, so in both polygons' boxes,
/// so in O and in each edge's box, and (the predicates being exact, the perturbation
/// infinitesimal) no pair outside that set can cross. The pairs kept are tested in the
/// all-pairs order (P edges ascending, Q edges ascending), so the crossings and their
/// order are the all-pairs loop's (a property test compares the two bit for bit). For a
/// shallow contact of two 10-gons that is a few pairs instead of a hundred.
fn clip(
    p: &[Vec2],
    q: &[Vec2],
    origin: Vec2,
    swapped: bool,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    let n = p.len();
    let m = q.len();
    let mut cr = std::mem::take(&mut scratch.cr);
    let mut qe = std::mem::take(&mut scratch.qedges);
    cr.clear();
    qe.clear();
    let ((plo, phi), (qlo, qhi)) = (bbox_local(p), bbox_local(q));
    let (olo, ohi) = (select_max(plo, qlo), select_min(phi, qhi));
    let meets_o =
        |lo: Vec2, hi: Vec2| !(hi.x < olo.x || ohi.x < lo.x || hi.y < olo.y || ohi.y < lo.y);
    for j in 0..m {
        let (b0, b1) = (q[j], q[if j + 1 == m { 0 } else { j + 1 }]);
        let (lo, hi) = (select_min(b0, b1), select_max(b0, b1));
        if meets_o(lo, hi) {
            qe.push((j as u32, lo, hi));
        }
    }
    if !qe.is_empty() {
        for i in 0..n {
            let (a0, a1) = (p[i], p[if i + 1 == n { 0 } else { i + 1 }]);
            let (elo, ehi) = (select_min(a0, a1), select_max(a0, a1));
            if !meets_o(elo, ehi) {
                continue;
            }
            let group_start = cr.len();
            for &(j, lo, hi) in &qe {
                if ehi.x < lo.x || hi.x < elo.x || ehi.y < lo.y || hi.y < elo.y {
                    continue;
                }
                let j = j as usize;
                let (b0, b1) = (q[j], q[if j + 1 == m { 0 } else { j + 1 }]);
                try_crossing(&mut cr, group_start, (i, a0, a1), (j, b0, b1), p, q);
            }
        }
    }
    scratch.qedges = qe;
    link(p, q, origin, swapped, cr, scratch, out);
}

/// The crossing of P edge `i` (a0 → a1) with Q edge `j` (b0 → b1), if they cross, inserted
/// into edge i's group of `cr` (from `group_start`) in order along the edge.
#[inline(always)]
fn try_crossing(
    cr: &mut Vec<Crossing>,
    group_start: usize,
    (i, a0, a1): (usize, Vec2, Vec2),
    (j, b0, b1): (usize, Vec2, Vec2),
    p: &[Vec2],
    q: &[Vec2],
) {
    let (s0, u0) = side_of_perturbed(a0, a1, b0);
    let (s1, u1) = side_of_perturbed(a0, a1, b1);
    if s0 == s1 {
        return;
    }
    let (r0, o0) = side_wrt_perturbed(b0, b1, a0);
    let (r1, o1) = side_wrt_perturbed(b0, b1, a1);
    if r0 == r1 {
        return;
    }
    push_crossing(
        cr,
        group_start,
        (i, a0, a1),
        (j, u0, u1),
        (o0, o1, r1),
        p,
        q,
    );
}

/// Push the crossing of P edge `i` (a0 → a1) with Q edge `j` found by the side tests
/// (`u0`, `u1`: orientation values of Q's end points w.r.t. the P edge; `o0`, `o1`: of P's
/// w.r.t. the Q edge; `r1`: the side of a1), inserted into edge i's group of `cr` (from
/// `group_start`) in order along the edge.
#[inline(always)]
fn push_crossing(
    cr: &mut Vec<Crossing>,
    group_start: usize,
    (i, a0, a1): (usize, Vec2, Vec2),
    (j, u0, u1): (usize, f64, f64),
    (o0, o1, r1): (f64, f64, i8),
    p: &[Vec2],
    q: &[Vec2],
) {
    let ta = param(o0, o1);
    cr.push(Crossing {
        i: i as u32,
        j: j as u32,
        ta,
        tb: param(u0, u1),
        point: a0 + (a1 - a0) * ta,
        entry: r1 > 0,
        visited: false,
        qpos: 0,
    });
    // Insertion into this P edge's group, ordered along the edge (by swaps: a crossing
    // built on the stack and copied twice stalled on store forwarding, the largest single
    // cost of a resting pile's contacts).
    let mut k = cr.len() - 1;
    while k > group_start && before_on_p(&cr[k], &cr[k - 1], p, q) {
        cr.swap(k, k - 1);
        k -= 1;
    }
}

/// The all-pairs crossing search [`clip`] replaced (every P edge against Q's box, then
/// against every Q edge): the reference of its property test.
#[cfg(test)]
fn clip_all_pairs(
    p: &[Vec2],
    q: &[Vec2],
    origin: Vec2,
    swapped: bool,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    let n = p.len();
    let m = q.len();
    let mut cr = std::mem::take(&mut scratch.cr);
    cr.clear();
    let (qlo, qhi) = bbox_local(q);
    for i in 0..n {
        let a0 = p[i];
        let a1 = p[(i + 1) % n];
        let (elo, ehi) = (a0.inf(&a1), a0.sup(&a1));
        if ehi.x < qlo.x || qhi.x < elo.x || ehi.y < qlo.y || qhi.y < elo.y {
            continue;
        }
        let group_start = cr.len();
        for j in 0..m {
            let b0 = q[j];
            let b1 = q[(j + 1) % m];
            if ehi.x < b0.x.min(b1.x)
                || b0.x.max(b1.x) < elo.x
                || ehi.y < b0.y.min(b1.y)
                || b0.y.max(b1.y) < elo.y
            {
                continue;
            }
            try_crossing(&mut cr, group_start, (i, a0, a1), (j, b0, b1), p, q);
        }
    }
    link(p, q, origin, swapped, cr, scratch, out);
}

/// [`clip`] of P against the wall rectangle Q of [`halfplane_overlaps_into`], whose edge 0
/// (Q[0] → Q[1]) lies on the wall line and whose other edges lie at least twice P's
/// radius about the foot point away from every vertex of P, so no edge of P can reach them.
/// Only edge 0 is tested then, with each P vertex's side of it found once (the general
/// loop tests every P edge against all four edges and each vertex twice): the same
/// crossings, in the same order, from the same predicates on the same values, so the same
/// bits as [`clip`] (checked against it by a property test).
fn clip_wall(
    p: &[Vec2],
    q: &[Vec2],
    origin: Vec2,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    let n = p.len();
    let mut cr = std::mem::take(&mut scratch.cr);
    let mut side = std::mem::take(&mut scratch.side);
    cr.clear();
    let (qlo, qhi) = bbox_local(q);
    let (b0, b1) = (q[0], q[1]);
    let (wlo, whi) = (select_min(b0, b1), select_max(b0, b1));
    side.clear();
    side.extend(p.iter().map(|&a| side_wrt_perturbed(b0, b1, a)));
    for i in 0..n {
        let i1 = if i + 1 == n { 0 } else { i + 1 };
        let ((r0, o0), (r1, o1)) = (side[i], side[i1]);
        if r0 == r1 {
            continue;
        }
        let (a0, a1) = (p[i], p[i1]);
        let (elo, ehi) = (select_min(a0, a1), select_max(a0, a1));
        if ehi.x < qlo.x || qhi.x < elo.x || ehi.y < qlo.y || qhi.y < elo.y {
            continue;
        }
        if ehi.x < wlo.x || whi.x < elo.x || ehi.y < wlo.y || whi.y < elo.y {
            continue;
        }
        let (s0, u0) = side_of_perturbed(a0, a1, b0);
        let (s1, u1) = side_of_perturbed(a0, a1, b1);
        if s0 == s1 {
            continue;
        }
        // One crossing per P edge (only edge 0 of Q can be crossed): its group is itself.
        let group_start = cr.len();
        push_crossing(
            &mut cr,
            group_start,
            (i, a0, a1),
            (0, u0, u1),
            (o0, o1, r1),
            p,
            q,
        );
    }
    scratch.side = side;
    link(p, q, origin, false, cr, scratch, out);
}

/// Second half of [`clip`]: the crossings `cr` (grouped by P edge, ordered along each)
/// linked into the overlap regions, or containment when there are none.
fn link(
    p: &[Vec2],
    q: &[Vec2],
    origin: Vec2,
    swapped: bool,
    mut cr: Vec<Crossing>,
    scratch: &mut OverlapScratch,
    out: &mut Vec<OverlapRegion>,
) {
    let n = p.len();
    let m = q.len();
    let noise = NOISE_AREA * diag2(p).min(diag2(q));
    let mut qorder = std::mem::take(&mut scratch.qorder);
    qorder.clear();
    let kcount = cr.len();
    if kcount == 0 {
        // No crossing: containment or disjoint.
        if point_in_polygon_perturbed(q, p[0], true) {
            push_whole(p, origin, noise, scratch, out);
        } else if point_in_polygon_perturbed(p, q[0], false) {
            push_whole(q, origin, noise, scratch, out);
        }
        scratch.cr = cr;
        scratch.qorder = qorder;
        return;
    }

    // Order along Q: by edge, then along the edge.
    for k in 0..kcount as u32 {
        let mut pos = qorder.len();
        qorder.push(k);
        while pos > 0 {
            let prev = &cr[qorder[pos - 1] as usize];
            let cur = &cr[k as usize];
            let goes_before = cur.j < prev.j || (cur.j == prev.j && before_on_q(cur, prev, p, q));
            if !goes_before {
                break;
            }
            qorder[pos] = qorder[pos - 1];
            pos -= 1;
        }
        qorder[pos] = k;
    }
    for (pos, &k) in qorder.iter().enumerate() {
        cr[k as usize].qpos = pos as u32;
    }

    // Link the crossings into loops.
    for start in 0..kcount {
        if cr[start].visited || !cr[start].entry {
            continue;
        }
        let mut crossings = scratch.spare.pop().unwrap_or_default();
        let mut acc = LoopAcc::new(cr[start].point);
        let mut grad = Vec2::zeros();
        let mut moment = 0.0;
        let mut cur = start;
        let mut steps = 0;
        loop {
            steps += 1;
            cr[cur].visited = true;
            let nxt = (cur + 1) % kcount;
            // Along P from cur to nxt.
            let (ic, inx) = (cr[cur].i as usize, cr[nxt].i as usize);
            let count = if nxt > cur { inx - ic } else { n - ic + inx };
            for t in 1..=count {
                acc.add(p[(ic + t) % n]);
            }
            let g = cr[cur].point;
            let h = cr[nxt].point;
            acc.add(h);
            let gk = rot_cw(h - g);
            grad += gk;
            moment += cross(0.5 * (g + h), gk);
            crossings.push(g);
            crossings.push(h);
            cr[nxt].visited = true;
            // Along Q from nxt to the next crossing.
            let qp = cr[nxt].qpos as usize;
            let qn = (qp + 1) % kcount;
            let e = qorder[qn] as usize;
            let (jh, je) = (cr[nxt].j as usize, cr[e].j as usize);
            let count = if qn > qp { je - jh } else { m - jh + je };
            for t in 1..=count {
                acc.add(q[(jh + t) % m]);
            }
            if e == start || cr[e].visited || !cr[e].entry || steps > kcount {
                break;
            }
            acc.add(cr[e].point);
            cur = e;
        }
        let (area, centroid) = acc.finish();
        if area.partial_cmp(&noise) != Some(Ordering::Greater)
            || !grad.x.is_finite()
            || !grad.y.is_finite()
        {
            crossings.clear();
            scratch.spare.push(crossings);
            continue;
        }
        let (grad, moment_local) = if swapped {
            // a is Q: its arcs run from each P exit to the next P entry.
            crossings.rotate_left(1);
            (-grad, -moment)
        } else {
            (grad, moment)
        };
        let contact_local = if crossings.len() == 2 {
            0.5 * (crossings[0] + crossings[1])
        } else {
            let g2 = grad.norm_squared();
            if g2 > 0.0 {
                centroid + rot_cw(grad) * ((moment_local - cross(centroid, grad)) / g2)
            } else {
                centroid
            }
        };
        for c in crossings.iter_mut() {
            *c += origin;
        }
        out.push(OverlapRegion {
            area,
            grad,
            moment: moment_local + cross(origin, grad),
            contact_point: contact_local + origin,
            crossings,
            centroid: centroid + origin,
        });
    }
    scratch.cr = cr;
    scratch.qorder = qorder;
}

/// Crossing parameter t = o0 / (o0 − o1) clamped to [0, 1].
#[inline]
fn param(o0: f64, o1: f64) -> f64 {
    let d = o0 - o1;
    if d == 0.0 {
        return 0.5;
    }
    (o0 / d).clamp(0.0, 1.0)
}

#[inline]
fn bbox_local(v: &[Vec2]) -> (Vec2, Vec2) {
    let mut lo = v[0];
    let mut hi = v[0];
    for p in &v[1..] {
        lo = select_min(lo, *p);
        hi = select_max(hi, *p);
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn square(x: f64, y: f64, s: f64) -> Vec<Vec2> {
        vec![v(x, y), v(x + s, y), v(x + s, y + s), v(x, y + s)]
    }

    #[test]
    fn shifted_unit_squares() {
        let a = square(0.0, 0.0, 1.0);
        let b = square(0.5, -0.5, 1.0);
        let r = polygon_overlaps(&a, &b);
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].area, 0.25);
        assert!((r[0].grad - v(0.5, -0.5)).norm() < 1e-15);
        assert!((r[0].centroid - v(0.75, 0.25)).norm() < 1e-15);
        assert_eq!(r[0].crossings.len(), 2);
        assert!((r[0].crossings[0] - v(0.5, 0.0)).norm() < 1e-15);
        assert!((r[0].crossings[1] - v(1.0, 0.5)).norm() < 1e-15);
        let s = polygon_overlaps(&b, &a);
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].area, r[0].area);
        assert_eq!(s[0].grad, -r[0].grad);
        assert_eq!(s[0].moment, -r[0].moment);
    }

    #[test]
    fn containment_has_zero_grad() {
        let a = square(0.0, 0.0, 3.0);
        let b = square(1.0, 1.0, 1.0);
        for r in [polygon_overlaps(&a, &b), polygon_overlaps(&b, &a)] {
            assert_eq!(r.len(), 1);
            assert_eq!(r[0].area, 1.0);
            assert_eq!(r[0].grad, Vec2::zeros());
            assert!(r[0].crossings.is_empty());
        }
    }

    /// Every field of two region lists, bit for bit.
    fn same_bits(a: &[OverlapRegion], b: &[OverlapRegion]) -> Result<(), String> {
        let bits = |r: &OverlapRegion| {
            let mut v = vec![r.area, r.grad.x, r.grad.y, r.moment];
            v.extend([
                r.contact_point.x,
                r.contact_point.y,
                r.centroid.x,
                r.centroid.y,
            ]);
            v.extend(r.crossings.iter().flat_map(|c| [c.x, c.y]));
            v.into_iter().map(f64::to_bits).collect::<Vec<_>>()
        };
        if a.len() != b.len() {
            return Err(format!("{} regions vs {}", a.len(), b.len()));
        }
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            if bits(x) != bits(y) {
                return Err(format!("region {k}: {x:?} vs {y:?}"));
            }
        }
        Ok(())
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]
        /// The wall clipper gives the general clipper's regions bit for bit: star-shaped
        /// (often concave, several regions) polygons of 3–12 vertices at any angle, cut by
        /// the four box walls and by oblique half-planes, shallow to fully embedded, with
        /// vertices exactly on the wall line among them (radii on a coarse grid).
        #[test]
        fn wall_clipper_gives_the_general_clippers_bits(
            nv in 3usize..13,
            radii in proptest::collection::vec(0usize..5, 12),
            theta in 0.0f64..std::f64::consts::TAU,
            wall in 0usize..6,
            depth in -0.2f64..1.2,
            on_grid in proptest::bool::ANY,
        ) {
            let verts = star(nv, &radii, theta, v(0.0131, 0.0047), on_grid);
            let normal = [v(0.0, 1.0), v(0.0, -1.0), v(1.0, 0.0), v(-1.0, 0.0), v(0.6, 0.8), v(-0.28, 0.96)][wall];
            // The wall line at `depth` of the polygon's extent along −n (0: touching).
            let (lo, hi) = verts.iter().map(|p| p.dot(&normal)).fold((f64::MAX, f64::MIN), |(a, b), d| (a.min(d), b.max(d)));
            let mut point = normal * (lo + depth * (hi - lo));
            if on_grid && wall < 4 {
                point = v((point.x / 1e-4).round() * 1e-4, (point.y / 1e-4).round() * 1e-4);
            }
            let (mut s1, mut s2) = (OverlapScratch::new(), OverlapScratch::new());
            let (mut fast, mut general) = (Vec::new(), Vec::new());
            halfplane_clip(&verts, point, normal, &mut s1, &mut fast, false, Orientation::Any);
            halfplane_clip(&verts, point, normal, &mut s2, &mut general, true, Orientation::Any);
            if let Err(e) = same_bits(&fast, &general) {
                return Err(proptest::test_runner::TestCaseError::fail(e));
            }
            if !on_grid {
                // Off the grid the star is counter-clockwise with positive area: declaring
                // so (the DEM's entry point) changes nothing.
                halfplane_clip(&verts, point, normal, &mut s1, &mut fast, false, Orientation::Ccw);
                if let Err(e) = same_bits(&fast, &general) {
                    return Err(proptest::test_runner::TestCaseError::fail(format!("ccw: {e}")));
                }
            }
        }
    }

    /// A star-shaped polygon (concave when the radii differ), counter-clockwise.
    fn star(nv: usize, radii: &[usize], theta: f64, c: Vec2, grid: bool) -> Vec<Vec2> {
        (0..nv)
            .map(|k| {
                let t = theta + k as f64 * std::f64::consts::TAU / nv as f64;
                let r = 1.0e-3 * (0.4 + 0.15 * radii[k] as f64);
                let (x, y) = (c.x + r * t.cos(), c.y + r * t.sin());
                if grid {
                    v((x / 1e-4).round() * 1e-4, (y / 1e-4).round() * 1e-4)
                } else {
                    v(x, y)
                }
            })
            .collect()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]
        /// The culled crossing search gives the all-pairs search's regions bit for bit:
        /// two stars of 3–12 vertices (concave, so often several regions) at any angles
        /// and offsets from deep overlap to apart, on a coarse grid half of the time
        /// (shared vertices, vertices on edges, collinear edges: the perturbed cases).
        #[test]
        fn culled_clipper_gives_the_all_pairs_bits(
            (na, nb) in (3usize..13, 3usize..13),
            ra in proptest::collection::vec(0usize..5, 12),
            rb in proptest::collection::vec(0usize..5, 12),
            (ta, tb) in (0.0f64..std::f64::consts::TAU, 0.0f64..std::f64::consts::TAU),
            (dx, dy) in (-2.2e-3f64..2.2e-3, -2.2e-3f64..2.2e-3),
            grid in proptest::bool::ANY,
        ) {
            let a = star(na, &ra, ta, v(0.0131, 0.0047), grid);
            let b = star(nb, &rb, tb, v(0.0131 + dx, 0.0047 + dy), grid);
            // The clipper's own preparation: local coordinates, counter-clockwise.
            let origin = a[0];
            let (mut p, mut q) = (Vec::new(), Vec::new());
            load_local(&a, origin, &mut p, Orientation::Any);
            load_local(&b, origin, &mut q, Orientation::Any);
            let (mut s1, mut s2) = (OverlapScratch::new(), OverlapScratch::new());
            let (mut culled, mut all) = (Vec::new(), Vec::new());
            for swapped in [false, true] {
                clip(&p, &q, origin, swapped, &mut s1, &mut culled);
                clip_all_pairs(&p, &q, origin, swapped, &mut s2, &mut all);
                if let Err(e) = same_bits(&culled, &all) {
                    return Err(proptest::test_runner::TestCaseError::fail(e));
                }
                s1.recycle(&mut culled);
                s2.recycle(&mut all);
            }
        }
    }

    #[test]
    fn halfplane_cut_of_square() {
        let a = square(0.0, -0.25, 1.0);
        let r = halfplane_overlaps(&a, v(0.0, 0.0), v(0.0, 2.0));
        assert_eq!(r.len(), 1);
        assert!((r[0].area - 0.25).abs() < 1e-15);
        // Moving a up (+y) reduces the overlap by its width 1.
        assert!((r[0].grad - v(0.0, -1.0)).norm() < 1e-12);
        assert!((r[0].normal().unwrap() - v(0.0, 1.0)).norm() < 1e-12);
    }
}
