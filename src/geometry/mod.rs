//! Geometry of polygonal particles: simple polygons (convex or concave) with their mass
//! properties and immersed-boundary markers ([`polygon`]), and the overlap regions between two
//! polygons or a polygon and a wall with the area derivatives of the energy-conserving contact
//! model ([`overlap`]; Feng & Owen 2004, Feng 2021; paper §2.1, Eqs. 1–7).
//!
//! Never calls MPI; pure functions of the vertices handed in. Units: SI — lengths in m, areas
//! in m², second moments of area in m⁴; masses and inertias are per unit depth (kg/m, kg·m).
//!
//! Public API (stable; changes are listed here):
//!
//! * [`Vec2`] = `nalgebra::Vector2<f64>`.
//! * [`Polygon`]: `new(&[Vec2])`, `regular`, `disk`, `star`, `rectangle`; `vertices`, `area`,
//!   `perimeter`, `reference_centroid`, `bounding_radius`, `polar_second_moment`, `mass`,
//!   `moment_of_inertia`, `world_vertices(_into)`, `aabb`, `markers`, `markers_per_edge`,
//!   `contains(_world)`; errors are [`GeometryError`].
//! * [`Marker`] `{ body_pos, arc_len }`, [`Aabb`] `{ min, max }`, [`body_to_world`],
//!   [`world_to_body`].
//! * [`polygon_overlaps`]`(a_world, b_world) -> Vec<OverlapRegion>` and
//!   [`halfplane_overlaps`]`(a_world, point, outward_normal) -> Vec<OverlapRegion>`, plus the
//!   allocation-free `*_into` variants taking an [`OverlapScratch`] and an output `Vec`.
//! * [`OverlapRegion`] `{ area, grad, moment, contact_point, crossings, centroid }` with
//!   `width()`, `normal()`, `tangent()`, `d_area_d_theta_a(c_a)`, `d_area_d_theta_b(c_b)`.

pub mod distance;
pub mod hull;
pub mod overlap;
pub mod polygon;
mod predicates;

/// 2D vector of f64 (m, m/s, N/m … as the context says).
pub type Vec2 = nalgebra::Vector2<f64>;

pub use distance::{
    cell_areas, cell_areas_in, clip_half_plane, clipped_area_in_box, polygon_gap, shoelace_area,
};
pub use hull::hull_moments;
pub use overlap::{
    halfplane_overlaps, halfplane_overlaps_ccw_into, halfplane_overlaps_into, polygon_overlaps,
    polygon_overlaps_ccw_into, polygon_overlaps_into, OverlapRegion, OverlapScratch,
};
pub use polygon::{body_to_world, world_to_body, Aabb, GeometryError, Marker, Polygon};
