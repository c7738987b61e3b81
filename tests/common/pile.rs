//! The settled pile of `benches/dem_pile.rs`, shared with its test (tests/dem_contact.rs,
//! `equilibrium_pile_stays_at_rest_without_sliding`): N polygons built directly in static
//! equilibrium. A lattice-aligned checkerboard of regular octagons and regular dodecagons,
//! both s = 1 cm across the flats and with flats on the axes, in an even number (~√N) of
//! columns between a floor and two side walls, every lattice neighbour pair in flat-on-flat
//! contact; the overlap of each contact solved from the load it carries with the Hertz law
//! F = k_n A^{1/2} d (paper Eq. 5) and the exact region of a flat contact ([`flat_force`]).
//! See the module doc of `benches/dem_pile.rs` for the construction in full.
//! Included with `#[path]` by both (not a test target of its own: it lives in a directory).
#![allow(dead_code)]

use std::f64::consts::PI;
use std::sync::Arc;

use polylbm::dem::world::DemSettings;
use polylbm::dem::{ContactLaw, ContactParams, DemWorld, Domain, Particle, Walls};
use polylbm::geometry::{Polygon, Vec2};

/// Width across the flats of both shapes = lattice pitch, m.
pub const S: f64 = 0.01;
/// Octagon density, kg/m³.
pub const RHO: f64 = 2650.0;
/// Gravity, m/s².
pub const G: f64 = 9.81;

/// Regular n-gon of width `s` (m) across the flats, with a flat facing +x (and, for n a
/// multiple of 4, flats facing ±x and ±y).
fn flat_gon(n: usize, s: f64) -> Polygon {
    let half = PI / n as f64;
    Polygon::regular(n, 0.5 * s / half.cos(), half).unwrap()
}

/// Flat contact of a face of width `l` (m) of a regular n-gon pressed a depth δ (m) into a
/// wider flat face or a wall, Hertz law F = k_n A^{1/2} d, N/m per unit depth. The n-gon's
/// edges next to the face rise at the exterior angle β = 2π/n, so the region is a trapezoid:
/// A = l δ + δ² cot β, chord d = l + 2 δ cot β.
fn flat_force(kn: f64, l: f64, n: usize, delta: f64) -> f64 {
    let cot = 1.0 / (2.0 * PI / n as f64).tan();
    let area = l * delta + cot * delta * delta;
    kn * area.sqrt() * (l + 2.0 * cot * delta)
}

/// Overlap δ (m) at which [`flat_force`] carries `f` (N/m), by bisection (F increases with δ;
/// F(δ₀) ≥ f at δ₀ = (f / (k_n l^{3/2}))², the value of a rectangle).
fn flat_overlap(kn: f64, l: f64, n: usize, f: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, (f / (kn * l.powf(1.5))).powi(2));
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if flat_force(kn, l, n, mid) < f {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A pile of `n` particles in equilibrium (see the module doc) and its DEM step, s.
pub fn pile(n: usize) -> (DemWorld, f64) {
    // An even number of columns: each row then has an octagon at one end and a dodecagon at
    // the other, so the right wall is at the same x for every full row.
    let cols = (((n as f64).sqrt().ceil() as usize).max(2)).next_multiple_of(2);
    let rows = n.div_ceil(cols);
    let full_rows = n / cols;
    let cp = ContactParams {
        law: ContactLaw::Hertz,
        kn: 1e8,
        kt: 1e6,
        mu: 0.5,
        restitution: 0.3,
        tangential_damping: 1.0,
    };
    let kn = cp.kn;
    let oct = Arc::new(flat_gon(8, S));
    let dod = Arc::new(flat_gon(12, S));
    let rho_dod = RHO * oct.area() / dod.area();
    let sides = |i: usize, j: usize| if (i + j) % 2 == 0 { 8 } else { 12 };
    let face = |n: usize| S * (PI / n as f64).tan();
    let weight = RHO * G * oct.area();
    // Wall contact of an n-gon's face; pair contact: the dodecagon face inside the octagon's.
    let wall_overlap = |n: usize, f: f64| flat_overlap(kn, face(n), n, f);
    let pair_overlap = |f: f64| flat_overlap(kn, face(12), 12, f);
    let f_lat = 10.0 * weight;
    let d_lat = pair_overlap(f_lat);
    // Centre x of column i in row j, from the left wall; the incomplete top row is not
    // pre-loaded: 1 µm gaps.
    let x_of = |i: usize, j: usize| {
        if j < full_rows {
            0.5 * S - wall_overlap(sides(0, j), f_lat) + i as f64 * (S - d_lat)
        } else {
            0.5 * S + 1e-6 + i as f64 * (S + 1e-6)
        }
    };
    let x_right = |j: usize| x_of(cols - 1, j) + 0.5 * S - wall_overlap(sides(cols - 1, j), f_lat);
    let x_max = x_right(0);
    assert!((x_right(1) - x_max).abs() < 1e-12);

    let mut pos = vec![Vec2::zeros(); n];
    let mut height: f64 = 0.0;
    for i in 0..cols {
        let in_col: Vec<usize> = (0..rows).filter(|&j| j * cols + i < n).collect();
        let mut y = 0.0;
        for (k, &j) in in_col.iter().enumerate() {
            // Load under the particle: its weight and the weight of everything above it.
            let load = (in_col.len() - k) as f64 * weight;
            y += if k == 0 {
                0.5 * S - wall_overlap(sides(i, j), load)
            } else {
                S - pair_overlap(load)
            };
            pos[j * cols + i] = Vec2::new(x_of(i, j), y);
            height = height.max(y + 0.5 * S);
        }
    }

    let mut s = DemSettings::new(
        cp,
        Domain {
            min: Vec2::zeros(),
            max: Vec2::new(x_max, height + 0.05),
        },
    );
    s.walls = Walls {
        top: false,
        ..Walls::all()
    };
    s.gravity = Vec2::new(0.0, -G);
    s.dt_safety = 0.2;
    let mut w = DemWorld::new(s).unwrap();
    for (k, &p) in pos.iter().enumerate() {
        let (shape, rho) = match sides(k % cols, k / cols) {
            8 => (oct.clone(), RHO),
            _ => (dod.clone(), rho_dod),
        };
        w.add(Particle::new(k as u64 + 1, shape, rho, p, 0.0))
            .unwrap();
    }
    let dt = w.time_step_estimate().unwrap().dt_max;
    // A few steps to set up the contact history (springs, A_max) before timing.
    for _ in 0..50 {
        w.step(dt).unwrap();
    }
    (w, dt)
}
