//! Absorbing layers (sponges) next to open boundaries: over `width` cells from a velocity
//! inlet or a pressure outlet, the post-collision populations relax towards the
//! equilibrium of the side's target state,
//!
//!   f_i^* ← f_i^* − σ(d) [f_i^* − f_i^eq(ρ_t, u_t)],   σ(d) = σ_max ((W − d)/W)²,
//!
//! with d the distance (cells) of the cell centre from the side and W the width: σ rises
//! from 0 with zero slope at the layer's inner edge to ≈ σ_max at the side, so the layer
//! itself reflects little (the absorbing-layer term of Xu & Sagaut 2013, J. Comput. Phys.
//! 245, 14–42, applied as a relaxation after the collision; a quadratic profile as in
//! Israeli & Orszag 1981, J. Comput. Phys. 41, 115–135). σ is per step (lattice units),
//! 0 < σ_max ≤ 1.
//!
//! Targets: an inlet's (ρ_t = 1, u_t = the inlet's velocity as it acts now, with its
//! profile); an outlet's ρ_t = its density and u_t = the velocity of the inlet on the
//! opposite side at the same place along the side when that side is an inlet (the far
//! field of a channel or a box), else the cell's own velocity (then only the density and
//! the non-equilibrium part relax).
//!
//! A periodic side may carry a layer too: it relaxes towards the far field, ρ_t = the
//! density of the case's pressure outlet (1 without one) and u_t = the velocity of its
//! uniform velocity inlet (the cell's own velocity without one). Across the wrap the two
//! layers of a periodic direction form one band of twice the width, which takes out the
//! sound of the periodic images (a body hears its own images through a periodic direction;
//! layers at the inlet and the outlet never see that sound, which runs along the side).
//!
//! Where two layers meet (a corner) the larger σ and its side's target win. Only the
//! layers' cells are visited; a case without a sponge never calls this.

use super::boundary::{Side, Sides, SlabPlace};
use super::lattice::{equilibrium, CX, CY, Q};
use super::storage::{Populations, Slot};

/// The sponge of a case, lattice units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sponge {
    /// Width W of every layer (cells).
    pub width: usize,
    /// σ_max, per step.
    pub strength: f64,
    /// Which sides have a layer: left, right, bottom, top.
    pub sides: [bool; 4],
}

/// The far field of a case, for the layers of periodic sides: (ρ of its first pressure
/// outlet, else 1; u of its first uniform velocity inlet, else `None`: the cell's own).
fn far_field(sides: &Sides) -> (f64, Option<[f64; 2]>) {
    let all = [&sides.left, &sides.right, &sides.bottom, &sides.top];
    let rho = all
        .iter()
        .find_map(|s| match s {
            Side::PressureOutlet { rho } => Some(*rho),
            _ => None,
        })
        .unwrap_or(1.0);
    let u = all.iter().find_map(|s| match s {
        Side::VelocityInlet {
            u,
            parabolic: false,
            ..
        } => Some(*u),
        _ => None,
    });
    (rho, u)
}

/// Target (ρ, u) of a layer at profile coordinate `s` ∈ [0, 1] along its side, given the
/// opposite side and the far field ([`far_field`], for periodic sides); `None` for the
/// velocity: the cell's own.
fn target(
    side: &Side,
    opposite: &Side,
    s: f64,
    far: (f64, Option<[f64; 2]>),
) -> (f64, Option<[f64; 2]>) {
    let inlet = |side: &Side| match *side {
        Side::VelocityInlet { u, parabolic, .. } => {
            let a = if parabolic { 4.0 * s * (1.0 - s) } else { 1.0 };
            Some([u[0] * a, u[1] * a])
        }
        _ => None,
    };
    match side {
        Side::VelocityInlet { .. } => (1.0, inlet(side)),
        Side::PressureOutlet { rho } => (*rho, inlet(opposite)),
        Side::Periodic => far,
        // Validated: layers sit on open or periodic sides only.
        _ => (1.0, None),
    }
}

impl Sponge {
    /// σ at distance `d` (cells, cell centre) from the side; 0 from the inner edge on.
    fn sigma(&self, d: f64) -> f64 {
        let w = self.width as f64;
        if d >= w {
            0.0
        } else {
            let xi = (w - d) / w;
            self.strength * xi * xi
        }
    }

    /// Relax the current post-collision state of the slab's layer cells (see the module
    /// doc), `sides` as they act now (the waveforms and ramps applied). Row by row: the
    /// layer cells' σ and target first, then one pass per direction over the row's slice.
    pub fn apply(&self, pops: &mut Populations, sides: &Sides, place: &SlabPlace) {
        let (nx, ny) = (place.nx, place.ny);
        let w = self.width;
        let [left, right, bottom, top] = self.sides;
        // Per cell of the current row: σ, ρ_t, u_t (NaN in u_t[0]: the cell's own velocity).
        let (mut sig, mut rho_t, mut ux, mut uy) =
            (vec![0.0; nx], vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]);
        let mut cells: Vec<usize> = Vec::with_capacity(nx);
        // Rows outside the bottom/top layers share one pattern (cells, σ, targets) when the
        // left/right targets do not depend on y (no parabolic profile, no own velocity):
        // formed once, at the first such row.
        let y_free = |side: &Side, opp: &Side| match side {
            Side::VelocityInlet { parabolic, .. } => !parabolic,
            Side::PressureOutlet { .. } => matches!(
                opp,
                Side::VelocityInlet {
                    parabolic: false,
                    ..
                }
            ),
            _ => false,
        };
        let x_uniform = (!left || y_free(&sides.left, &sides.right))
            && (!right || y_free(&sides.right, &sides.left));
        let mut pattern = false;
        let far = far_field(sides);
        for y in 0..ny {
            let gy = place.y0 + y;
            let in_y = (bottom && gy < w) || (top && gy + w >= place.ny_global);
            let s_y = (gy as f64 + 0.5) / place.ny_global as f64;
            let reuse = pattern && !in_y && x_uniform;
            pattern = !in_y && x_uniform;
            if reuse {
                Self::relax_row(pops, y as isize, &cells, &sig, &rho_t, &ux, &uy);
                continue;
            }
            cells.clear();
            if in_y {
                cells.extend(0..nx);
            } else {
                let lw = if left { w.min(nx) } else { 0 };
                let rw = if right {
                    nx.saturating_sub(w).max(lw)
                } else {
                    nx
                };
                cells.extend((0..lw).chain(rw..nx));
            }
            let mut own = false;
            cells.retain(|&x| {
                let s_x = (x as f64 + 0.5) / nx as f64;
                // (on, distance, side, opposite, profile coordinate) of each layer.
                let layers = [
                    (left, x as f64 + 0.5, &sides.left, &sides.right, s_y),
                    (right, (nx - x) as f64 - 0.5, &sides.right, &sides.left, s_y),
                    (bottom, gy as f64 + 0.5, &sides.bottom, &sides.top, s_x),
                    (
                        top,
                        (place.ny_global - gy) as f64 - 0.5,
                        &sides.top,
                        &sides.bottom,
                        s_x,
                    ),
                ];
                let mut best: Option<(f64, &Side, &Side, f64)> = None;
                for (on, d, side, opp, s) in layers {
                    let sg = if on { self.sigma(d) } else { 0.0 };
                    if sg > 0.0 && best.map_or(true, |b| sg > b.0) {
                        best = Some((sg, side, opp, s));
                    }
                }
                let Some((sg, side, opp, s)) = best else {
                    return false;
                };
                let (r, u) = target(side, opp, s, far);
                sig[x] = sg;
                rho_t[x] = r;
                match u {
                    Some(u) => (ux[x], uy[x]) = (u[0], u[1]),
                    None => {
                        own = true;
                        ux[x] = f64::NAN;
                    }
                }
                true
            });
            if cells.is_empty() {
                continue;
            }
            let yi = y as isize;
            if own {
                // The cells' own velocity from their post-collision moments.
                let (mut r, mut jx, mut jy) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]);
                // The layer's cells only, read in place (a copy of every whole row, 9 per
                // layer row and step, cost more than the sums for a side layer of a few
                // columns).
                crate::with_slot!(pops, S => {
                    for q in 0..Q {
                        let row = pops.post_row::<S>(q, yi);
                        for &x in &cells {
                            let f = row[x].load(q);
                            r[x] += f;
                            jx[x] += f * CX[q] as f64;
                            jy[x] += f * CY[q] as f64;
                        }
                    }
                });
                for &x in &cells {
                    if ux[x].is_nan() {
                        (ux[x], uy[x]) = (jx[x] / r[x], jy[x] / r[x]);
                    }
                }
            }
            Self::relax_row(pops, yi, &cells, &sig, &rho_t, &ux, &uy);
        }
    }

    /// f ← f − σ (f − f^eq(ρ_t, u_t)) of the `cells` of row `y`, per direction.
    fn relax_row(
        pops: &mut Populations,
        y: isize,
        cells: &[usize],
        sig: &[f64],
        rho_t: &[f64],
        ux: &[f64],
        uy: &[f64],
    ) {
        crate::with_slot!(pops, S => {
            for q in 0..Q {
                let row = pops.post_row_mut::<S>(q, y);
                for &x in cells {
                    let feq = equilibrium(q, rho_t[x], ux[x], uy[x]);
                    let f = row[x].load(q);
                    row[x] = S::store(f - sig[x] * (f - feq), q);
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lbm::macroscopic;

    /// A one-slab box of `nx` × `ny` cells at the uniform equilibrium of (ρ, u): a uniform
    /// inlet of (0.05, 0) at the left, an outlet of density `rho_out` at the right, y
    /// periodic.
    fn inlet_outlet_box(
        nx: usize,
        ny: usize,
        rho_out: f64,
        (rho, ux, uy): (f64, f64, f64),
    ) -> (SlabPlace, Populations, Sides) {
        let place = SlabPlace {
            nx,
            ny_global: ny,
            y0: 0,
            ny,
        };
        let mut pops = Populations::new(nx, ny);
        macroscopic::initialise(&mut pops, 0, |_, _| (rho, ux, uy));
        let sides = Sides {
            left: Side::VelocityInlet {
                u: [0.05, 0.0],
                parabolic: false,
                ramp_steps: 0.0,
            },
            right: Side::PressureOutlet { rho: rho_out },
            bottom: Side::Periodic,
            top: Side::Periodic,
        };
        (place, pops, sides)
    }

    #[test]
    fn layer_relaxes_to_the_outlet_density_and_leaves_the_interior_alone() {
        let (place, mut pops, sides) = inlet_outlet_box(20, 4, 1.0, (1.01, 0.02, 0.0));
        let sp = Sponge {
            width: 5,
            strength: 1.0,
            sides: [false, true, false, false],
        };
        sp.apply(&mut pops, &sides, &place);
        let rho = |x: isize| (0..Q).map(|q| pops.get(q, x, 1)).sum::<f64>();
        // Outermost cell: σ = ((5 − 0.5)/5)² = 0.81 of the way to ρ = 1.
        assert!((rho(19) - (1.01 - 0.81 * 0.01)).abs() < 1e-12);
        // The cells left of the layer are untouched, to the bit.
        let before = equilibrium(1, 1.01, 0.02, 0.0);
        assert_eq!(pops.get(1, 14, 1), before);
        // Target velocity: the opposite inlet's.
        let jx: f64 = (0..Q).map(|q| pops.get(q, 19, 1) * CX[q] as f64).sum();
        let want = 0.19 * 1.01 * 0.02 + 0.81 * 0.05;
        assert!((jx - want).abs() < 1e-12, "{jx} vs {want}");
    }

    /// An outlet opposite a wall has no inlet to take a velocity from: its layer relaxes
    /// the density and keeps each cell's own velocity (read from the cell's populations),
    /// in f64 and with f32 storage.
    #[test]
    fn outlet_layer_without_an_inlet_keeps_the_cells_own_velocity() {
        let (place, _, mut sides) = inlet_outlet_box(20, 4, 1.0, (1.01, 0.02, 0.0));
        sides.left = Side::Wall;
        for precision in [super::super::Precision::F64, super::super::Precision::F32] {
            let mut pops = Populations::with_storage(20, 4, Default::default(), precision);
            macroscopic::initialise(&mut pops, 0, |x, _| (1.01, 0.02 + 1e-4 * x, 0.001));
            let sp = Sponge {
                width: 5,
                strength: 1.0,
                sides: [false, true, false, false],
            };
            let moments = |p: &Populations| {
                let (mut r, mut jx, mut jy) = (0.0, 0.0, 0.0);
                for q in 0..Q {
                    let f = p.get(q, 19, 1);
                    (r, jx, jy) = (r + f, jx + f * CX[q] as f64, jy + f * CY[q] as f64);
                }
                (r, jx, jy)
            };
            let (r0, jx0, jy0) = moments(&pops);
            sp.apply(&mut pops, &sides, &place);
            let (r, jx, jy) = moments(&pops);
            // σ = 0.81 of the way to ρ = 1 at the cell's own u = j / ρ.
            let sg = 0.81;
            let tol = if precision == super::super::Precision::F64 {
                1e-12
            } else {
                1e-7
            };
            assert!(
                (r - (r0 + sg * (1.0 - r0))).abs() < tol,
                "{precision:?}: ρ {r}"
            );
            let want = |j0: f64| (1.0 - sg) * j0 + sg * 1.0 * j0 / r0;
            assert!((jx - want(jx0)).abs() < tol, "{precision:?}: jx {jx}");
            assert!((jy - want(jy0)).abs() < tol, "{precision:?}: jy {jy}");
        }
    }

    #[test]
    fn periodic_layers_relax_to_the_far_field_across_the_wrap() {
        // 6 × 10 cells, y periodic, layers of 3 cells at the bottom and the top: rows 0-2
        // and 7-9 form one band across the wrap; rows 3-6 are untouched.
        let (place, mut pops, sides) = inlet_outlet_box(6, 10, 0.99, (1.02, 0.01, 0.003));
        let sp = Sponge {
            width: 3,
            strength: 1.0,
            sides: [false, false, true, true],
        };
        sp.apply(&mut pops, &sides, &place);
        let moments = |y: isize| {
            let (mut r, mut jx, mut jy) = (0.0, 0.0, 0.0);
            for q in 0..Q {
                let f = pops.get(q, 2, y);
                (r, jx, jy) = (r + f, jx + f * CX[q] as f64, jy + f * CY[q] as f64);
            }
            (r, jx, jy)
        };
        // Outermost rows (0 and 9): σ = ((3 − 0.5)/3)² of the way to the far field
        // (ρ = 0.99 of the outlet, u = the inlet's (0.05, 0)), the same on both sides.
        let sg = (2.5f64 / 3.0).powi(2);
        for y in [0, 9] {
            let (r, jx, jy) = moments(y);
            assert!(
                (r - (1.02 + sg * (0.99 - 1.02))).abs() < 1e-12,
                "row {y}: ρ {r}"
            );
            let want_jx = (1.0 - sg) * 1.02 * 0.01 + sg * 0.99 * 0.05;
            assert!(
                (jx - want_jx).abs() < 1e-12,
                "row {y}: jx {jx} vs {want_jx}"
            );
            assert!(
                (jy - (1.0 - sg) * 1.02 * 0.003).abs() < 1e-12,
                "row {y}: jy {jy}"
            );
        }
        for y in 3..7 {
            assert_eq!(
                pops.get(5, 2, y),
                equilibrium(5, 1.02, 0.01, 0.003),
                "row {y}"
            );
        }
    }
}
