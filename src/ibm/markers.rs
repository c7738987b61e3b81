//! Lagrangian markers (boundary points) of many particles, in a fixed order.
//!
//! The order is part of the contract: particles by increasing global id, and within a
//! particle the markers in the order the particle's geometry lists them. Every rank that
//! holds a particle (owner or ghost) builds its markers identically, so marker b of particle
//! p has the same position, velocity and arc length everywhere, and every sum over markers
//! (spreading into a cell, force and torque on a particle) runs in this order whatever the
//! decomposition or thread count.

use std::ops::Range;

use super::grid::Grid;
use super::kernel::DeltaKernel;
use super::IbmError;

/// The markers of one particle inside a [`MarkerSet`].
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleMarkers {
    /// Global particle id (the set is sorted by it, strictly increasing).
    pub id: u64,
    /// Centroid x_c (lattice coordinates), the reference point of the torque.
    pub centre: [f64; 2],
    /// Indices of the particle's markers in the set.
    pub markers: Range<usize>,
}

/// Markers of a set of particles: positions X_b (lattice coordinates, unwrapped: a
/// particle straddling a periodic side keeps its markers contiguous, the IBM wraps the
/// stencils), desired velocities U_b (lattice units, h/Δt), arc lengths s_b (lattice
/// units, h) and the owning particle of each marker.
#[derive(Clone, Debug, Default)]
pub struct MarkerSet {
    pos: Vec<[f64; 2]>,
    vel: Vec<[f64; 2]>,
    ds: Vec<f64>,
    particle: Vec<u32>,
    particles: Vec<ParticleMarkers>,
}

impl MarkerSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Remove all markers, keeping the allocations (rebuild the set every time step).
    pub fn clear(&mut self) {
        self.pos.clear();
        self.vel.clear();
        self.ds.clear();
        self.particle.clear();
        self.particles.clear();
    }

    /// Append the markers of particle `id` (which must exceed every id already in the set)
    /// with centroid `centre`, marker positions X_b, desired velocities U_b and arc lengths
    /// s_b (all lattice units). Errors on unequal lengths, non-finite values, negative arc
    /// lengths or an id out of order.
    pub fn push_particle(
        &mut self,
        id: u64,
        centre: [f64; 2],
        positions: &[[f64; 2]],
        velocities: &[[f64; 2]],
        arc_lengths: &[f64],
    ) -> Result<(), IbmError> {
        if let Some(last) = self.particles.last() {
            if id <= last.id {
                return Err(IbmError::ParticleOrder {
                    previous: last.id,
                    next: id,
                });
            }
        }
        let n = positions.len();
        if velocities.len() != n || arc_lengths.len() != n {
            return Err(IbmError::Length {
                what: "marker velocities / arc lengths",
                got: velocities.len().min(arc_lengths.len()),
                expected: n,
            });
        }
        let finite = centre.iter().all(|v| v.is_finite())
            && positions.iter().flatten().all(|v| v.is_finite())
            && velocities.iter().flatten().all(|v| v.is_finite())
            && arc_lengths.iter().all(|s| s.is_finite() && *s >= 0.0);
        if !finite {
            return Err(IbmError::BadMarker { particle: id });
        }
        let index = u32::try_from(self.particles.len()).expect("fewer than 2^32 particles");
        let first = self.pos.len();
        self.pos.extend_from_slice(positions);
        self.vel.extend_from_slice(velocities);
        self.ds.extend_from_slice(arc_lengths);
        self.particle.extend(std::iter::repeat(index).take(n));
        self.particles.push(ParticleMarkers {
            id,
            centre,
            markers: first..first + n,
        });
        Ok(())
    }

    /// Append a rigid particle: the desired velocity of each marker is
    /// U_b = V + ω × (X_b − x_c) = (V_x − ω (Y_b − y_c), V_y + ω (X_b − x_c))
    /// (DESIGN.md, method step 2), lattice units.
    pub fn push_rigid_particle(
        &mut self,
        id: u64,
        centre: [f64; 2],
        velocity: [f64; 2],
        omega: f64,
        positions: &[[f64; 2]],
        arc_lengths: &[f64],
    ) -> Result<(), IbmError> {
        let vel: Vec<[f64; 2]> = positions
            .iter()
            .map(|p| {
                [
                    velocity[0] - omega * (p[1] - centre[1]),
                    velocity[1] + omega * (p[0] - centre[0]),
                ]
            })
            .collect();
        self.push_particle(id, centre, positions, &vel, arc_lengths)
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the set has no marker.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Marker positions X_b (lattice coordinates).
    pub fn positions(&self) -> &[[f64; 2]] {
        &self.pos
    }

    /// Desired marker velocities U_b (lattice units).
    pub fn velocities(&self) -> &[[f64; 2]] {
        &self.vel
    }

    /// Arc lengths s_b (lattice units).
    pub fn arc_lengths(&self) -> &[f64] {
        &self.ds
    }

    /// Index (into [`MarkerSet::particles`]) of the particle of each marker.
    pub fn particle_of(&self) -> &[u32] {
        &self.particle
    }

    /// The particles, sorted by id.
    pub fn particles(&self) -> &[ParticleMarkers] {
        &self.particles
    }

    /// Unwrapped rows `j0 .. j0 + support` that marker `b`'s stencil covers (some may be
    /// beyond a wall or be periodic images; see [`Grid::wrap_row`]).
    pub fn stencil_rows(&self, b: usize, kernel: DeltaKernel) -> Range<isize> {
        let j0 = kernel.stencil(self.pos[b][1]).start;
        j0..j0 + kernel.support() as isize
    }

    /// Unwrapped columns `i0 .. i0 + support` that marker `b`'s stencil covers.
    pub fn stencil_cols(&self, b: usize, kernel: DeltaKernel) -> Range<isize> {
        let i0 = kernel.stencil(self.pos[b][0]).start;
        i0..i0 + kernel.support() as isize
    }

    /// The **home row** of marker `b`: the global row of the cell containing X_b
    /// (floor(Y_b), wrapped if y is periodic, clamped into the lattice at a wall). It is
    /// always one of the marker's stencil rows when X_b is inside the lattice, so the rank
    /// owning it always computes the marker's force; that rank reports the marker's force
    /// for the per-particle sums (exactly one rank per marker).
    pub fn home_row(&self, b: usize, grid: &Grid) -> usize {
        let j = self.pos[b][1].floor() as isize;
        match grid.wrap_row(j) {
            Some(g) => g,
            None => j.clamp(0, grid.ny as isize - 1) as usize,
        }
    }
}

/// Arc lengths of markers on a closed curve (a polygon outline), lattice units: half the
/// distance to the previous marker plus half the distance to the next,
/// s_b = (|X_b − X_{b−1}| + |X_{b+1} − X_b|)/2, so Σ s_b is the perimeter.
pub fn closed_curve_arc_lengths(positions: &[[f64; 2]]) -> Vec<f64> {
    let n = positions.len();
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    (0..n)
        .map(|b| {
            let prev = positions[(b + n - 1) % n];
            let next = positions[(b + 1) % n];
            0.5 * (d(positions[b], prev) + d(next, positions[b]))
        })
        .collect()
}

/// Largest displacement of a retracted vertex marker, in units of the retraction distance r
/// (a miter limit): a corner sharper than 2·asin(1/3) ≈ 39° keeps its marker 3 r inward along
/// the bisector instead of on the intersection of the two retracted edges, which would run
/// off to infinity as the corner closes.
pub const RETRACTION_MITER_LIMIT: f64 = 3.0;

/// Markers of a polygon retracted inward by the distance `r` (same length unit as the
/// positions; `r` ≥ 0), after Breugem (2012), J. Comput. Phys. 231, 4469–4498:
/// the Lagrangian points of a diffuse-interface IBM are moved a distance r_d into the body
/// so that the *effective* boundary, which a delta kernel of finite width pushes outward by a
/// fraction of h, lands on the geometric one (he finds r_d ≈ 0.3 h for his kernel).
///
/// `vertices` is the polygon (either orientation); `markers` its boundary points in the order
/// [`crate::geometry::Polygon::markers`] gives them: vertex 0, the points inside edge 0,
/// vertex 1, … (vertex markers are exact copies of the vertices). A point inside edge k
/// (from v_k to v_{k+1}) moves by r n_k, n_k the edge's unit inward normal, so it lies on the
/// edge shifted inward by r. A vertex moves to the intersection of its two shifted edges,
///   d = r (n_{k−1} + n_k) / (1 + n_{k−1}·n_k),
/// along the bisector of the interior angle into the body, for a convex vertex and a reflex
/// vertex of a concave polygon alike (|d| = r / cos(φ/2), φ the turn of the outline at the
/// vertex, so that both adjacent edges move inward by r); |d| is capped at
/// [`RETRACTION_MITER_LIMIT`] · r. Edges of zero length (below 1e-12 of the polygon's size)
/// are skipped: a vertex takes the normals of the nearest proper edges before and after it.
/// Returns the markers unchanged when r = 0 or every edge is degenerate. The retracted
/// outline must stay a simple curve: r well below the inradius and the shortest edge.
pub fn retract_polygon_markers(
    vertices: &[[f64; 2]],
    markers: &[[f64; 2]],
    r: f64,
) -> Vec<[f64; 2]> {
    let n = vertices.len();
    if r == 0.0 || n < 3 {
        return markers.to_vec();
    }
    // Orientation: inward is to the left of the travel direction for counter-clockwise.
    let twice_area: f64 = (0..n)
        .map(|k| {
            let a = vertices[k];
            let b = vertices[(k + 1) % n];
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    let sign = if twice_area >= 0.0 { 1.0 } else { -1.0 };
    let size = vertices
        .iter()
        .flatten()
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let raw: Vec<Option<[f64; 2]>> = (0..n)
        .map(|k| {
            let a = vertices[k];
            let b = vertices[(k + 1) % n];
            let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
            let l = tx.hypot(ty);
            (l > 1e-12 * size).then(|| [-sign * ty / l, sign * tx / l])
        })
        .collect();
    if raw.iter().all(Option::is_none) {
        return markers.to_vec();
    }
    // The normal of the nearest proper edge at or before / at or after each edge (wrapping).
    let nearest = |k: usize, step: usize| {
        (0..n)
            .find_map(|j| raw[(k + step * j) % n])
            .expect("a proper edge")
    };
    let before: Vec<[f64; 2]> = (0..n).map(|k| nearest(k, n - 1)).collect();
    let after: Vec<[f64; 2]> = (0..n).map(|k| nearest(k, 1)).collect();
    let vertex_shift = |k: usize| {
        let a = before[(k + n - 1) % n];
        let b = after[k];
        let s = [a[0] + b[0], a[1] + b[1]];
        let c = 1.0 + a[0] * b[0] + a[1] * b[1];
        let len = s[0].hypot(s[1]);
        if len < 1e-12 {
            // The edges fold back onto each other (a 360° spike): move along the first.
            return [r * a[0], r * a[1]];
        }
        // |s|/c is the miter factor 1/cos(half the turn); cap it.
        let f = (r / c).min(RETRACTION_MITER_LIMIT * r / len);
        [f * s[0], f * s[1]]
    };
    let mut out = Vec::with_capacity(markers.len());
    let mut next_vertex = 0;
    for m in markers {
        let d = if next_vertex < n && *m == vertices[next_vertex] {
            next_vertex += 1;
            vertex_shift(next_vertex - 1)
        } else {
            let nk = after[next_vertex.max(1) - 1];
            [r * nk[0], r * nk[1]]
        };
        out.push([m[0] + d[0], m[1] + d[1]]);
    }
    debug_assert_eq!(next_vertex, n, "markers not in polygon order");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_must_increase() {
        let mut m = MarkerSet::new();
        m.push_particle(3, [0.0; 2], &[[1.0, 1.0]], &[[0.0; 2]], &[1.0])
            .unwrap();
        let e = m.push_particle(3, [0.0; 2], &[[1.0, 1.0]], &[[0.0; 2]], &[1.0]);
        assert!(matches!(e, Err(IbmError::ParticleOrder { .. })));
        m.push_particle(7, [0.0; 2], &[[2.0, 1.0]; 2], &[[0.0; 2]; 2], &[1.0; 2])
            .unwrap();
        assert_eq!(m.len(), 3);
        assert_eq!(m.particle_of(), &[0, 1, 1]);
        assert_eq!(m.particles()[1].markers, 1..3);
    }

    #[test]
    fn rejects_nan_and_length_mismatch() {
        let mut m = MarkerSet::new();
        let e = m.push_particle(0, [0.0; 2], &[[f64::NAN, 1.0]], &[[0.0; 2]], &[1.0]);
        assert!(matches!(e, Err(IbmError::BadMarker { .. })));
        let e = m.push_particle(0, [0.0; 2], &[[1.0, 1.0]], &[], &[1.0]);
        assert!(matches!(e, Err(IbmError::Length { .. })));
        assert!(m.is_empty());
    }

    #[test]
    fn rigid_velocity() {
        let mut m = MarkerSet::new();
        m.push_rigid_particle(
            0,
            [5.0, 5.0],
            [0.1, 0.0],
            0.01,
            &[[6.0, 5.0], [5.0, 7.0]],
            &[1.0; 2],
        )
        .unwrap();
        assert_eq!(m.velocities()[0], [0.1, 0.01]);
        assert_eq!(m.velocities()[1], [0.1 - 0.02, 0.0]);
    }

    #[test]
    fn home_row_is_a_stencil_row() {
        let grid = Grid {
            nx: 16,
            ny: 16,
            periodic_x: true,
            periodic_y: true,
        };
        let mut m = MarkerSet::new();
        let pos: Vec<[f64; 2]> = (0..200).map(|k| [3.0, -1.0 + k as f64 * 0.0937]).collect();
        let n = pos.len();
        m.push_particle(0, [0.0; 2], &pos, &vec![[0.0; 2]; n], &vec![1.0; n])
            .unwrap();
        for k in DeltaKernel::ALL {
            for b in 0..n {
                let home = m.home_row(b, &grid);
                assert!(
                    m.stencil_rows(b, k).any(|j| grid.wrap_row(j) == Some(home)),
                    "{k:?} marker {b}"
                );
            }
        }
    }

    use crate::geometry::Polygon;

    fn pts(poly: &Polygon, per_edge: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let v = poly.vertices().iter().map(|v| [v.x, v.y]).collect();
        let m = poly
            .markers_per_edge(per_edge)
            .iter()
            .map(|m| [m.body_pos.x, m.body_pos.y])
            .collect();
        (v, m)
    }

    /// Signed distance of `p` from the line through a→b, positive to the left.
    fn left_of(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
        let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
        (tx * (p[1] - a[1]) - ty * (p[0] - a[0])) / tx.hypot(ty)
    }

    #[test]
    fn retracted_square_markers_lie_on_the_shrunk_square() {
        // Side 10 centred on the origin, 3 points inside every edge; r = 0.3: every marker on
        // the square of half-side 4.7, the vertices at its corners.
        let sq = Polygon::rectangle(10.0, 10.0).unwrap();
        let (v, m) = pts(&sq, 3);
        let out = retract_polygon_markers(&v, &m, 0.3);
        assert_eq!(out.len(), 16);
        for p in &out {
            let e = p[0].abs().max(p[1].abs());
            assert!((e - 4.7).abs() < 1e-12, "{p:?}");
        }
        for k in 0..4 {
            let c = out[4 * k];
            assert!((c[0].abs() - 4.7).abs() < 1e-12 && (c[1].abs() - 4.7).abs() < 1e-12);
        }
        // Orientation does not matter (clockwise vertices as their own markers); r = 0 is the
        // identity.
        let cw: Vec<[f64; 2]> = v.iter().rev().copied().collect();
        for p in &retract_polygon_markers(&cw, &cw, 0.3) {
            assert!((p[0].abs().max(p[1].abs()) - 4.7).abs() < 1e-12, "{p:?}");
            assert!((p[0].abs() - 4.7).abs() < 1e-12 && (p[1].abs() - 4.7).abs() < 1e-12);
        }
        assert_eq!(retract_polygon_markers(&v, &m, 0.0), m);
    }

    #[test]
    fn retracted_disk_polygon_has_apothem_shrunk_by_r() {
        // The equal-area 128-gon of the Schäfer–Turek cylinder, D/h = 20 (R = 10 h), r = 0.3 h:
        // the retracted vertices are a regular 128-gon of apothem a − r, i.e. circumradius
        // R_c − r/cos(π/n); both are R − r to within 0.02 %.
        let (radius, n, r) = (10.0, 128, 0.3);
        let disk = Polygon::disk(radius, n).unwrap();
        let (v, m) = pts(&disk, 0);
        let rc = (v[0][0]).hypot(v[0][1]);
        let out = retract_polygon_markers(&v, &m, r);
        let cos = (std::f64::consts::PI / n as f64).cos();
        for p in &out {
            let d = p[0].hypot(p[1]);
            assert!((d - (rc - r / cos)).abs() < 1e-12, "{d}");
            assert!((d / (radius - r) - 1.0).abs() < 2e-4, "{d}");
        }
        // Markers between the vertices: on the shifted edges, at distance r inside.
        let (v, m) = pts(&disk, 2);
        let out = retract_polygon_markers(&v, &m, r);
        for (b, p) in out.iter().enumerate() {
            let k = b / 3;
            let d = left_of(v[k], v[(k + 1) % n], *p);
            assert!((d - r).abs() < 1e-12, "marker {b}: {d}");
        }
    }

    #[test]
    fn retracted_concave_star_moves_every_edge_inward() {
        // A 5-tip star (reflex vertices at the inner radius): every marker stays inside the
        // star and its distance to its edge(s) is r — at a reflex vertex as well — except
        // at a tip sharper than the miter limit, which moves exactly
        // RETRACTION_MITER_LIMIT · r.
        let star = Polygon::star(5, 10.0, 3.0, 0.1).unwrap();
        let (v, m) = pts(&star, 1);
        let r = 0.4;
        let out = retract_polygon_markers(&v, &m, r);
        let n = v.len();
        let (mut capped, mut reflex) = (0, 0);
        for k in 0..n {
            let (prev, this, next) = (v[(k + n - 1) % n], v[k], v[(k + 1) % n]);
            let p = out[2 * k];
            let moved = (p[0] - this[0]).hypot(p[1] - this[1]);
            let (d1, d2) = (left_of(prev, this, p), left_of(this, next, p));
            if (moved - RETRACTION_MITER_LIMIT * r).abs() < 1e-12 {
                capped += 1;
                assert!(d1 > 0.0 && d2 > 0.0 && d1 < r && d2 < r);
            } else {
                assert!(
                    (d1 - r).abs() < 1e-12 && (d2 - r).abs() < 1e-12,
                    "vertex {k}"
                );
            }
            let turn = (this[0] - prev[0]) * (next[1] - this[1])
                - (this[1] - prev[1]) * (next[0] - this[0]);
            if turn < 0.0 {
                // Reflex vertex (clockwise turn of the counter-clockwise outline): into the
                // body too, towards the centre, by r / cos(turn/2).
                reflex += 1;
                assert!(p[0].hypot(p[1]) < this[0].hypot(this[1]));
            }
            let q = out[2 * k + 1];
            assert!((left_of(this, next, q) - r).abs() < 1e-12);
            for p in [p, q] {
                assert!(star.contains(crate::geometry::Vec2::new(p[0], p[1])));
            }
        }
        assert_eq!(reflex, 5);
        assert_eq!(capped, 5, "the 5 tips (≈ 26°) are sharper than the limit");
    }

    #[test]
    fn retraction_survives_a_zero_length_edge() {
        // A unit square with its second vertex repeated: the empty edge is skipped, nothing
        // becomes NaN and both copies of the corner move to (1 − r, r).
        let v = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let out = retract_polygon_markers(&v, &v, 0.25);
        assert_eq!(out[0], [0.25, 0.25]);
        assert_eq!(out[1], [0.75, 0.25]);
        assert_eq!(out[2], [0.75, 0.25]);
        assert_eq!(out[3], [0.75, 0.75]);
        assert_eq!(out[4], [0.25, 0.75]);
    }

    #[test]
    fn arc_lengths_of_a_square_sum_to_perimeter() {
        let s = closed_curve_arc_lengths(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
        assert_eq!(s, vec![2.0; 4]);
    }
}
