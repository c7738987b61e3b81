//! Macroscopic fields from the populations, computed where needed (output, IBM), not every
//! step into memory.
//!
//! ρ = Σ_i f_i and u = (Σ_i f_i c_i + F/2)/ρ (Guo et al. 2002, Eq. 20) of the pre-collision
//! state f_i(x) = f_i^*(x − c_i): call after the halo is filled, before the sweep.

use rayon::prelude::*;

use super::lattice::{equilibrium, CX, CY, Q};
use super::spans::RowSpans;
use super::storage::{Populations, Slot};
use super::stream::Forcing;

/// Density and velocity (lattice units) of the interior cells, row-major `ny·nx`.
#[derive(Clone, Debug, Default)]
pub struct Fields {
    /// ρ per cell.
    pub rho: Vec<f64>,
    /// u_x per cell.
    pub ux: Vec<f64>,
    /// u_y per cell.
    pub uy: Vec<f64>,
}

/// Mutable row-major (ρ, u_x, u_y) arrays.
pub type FieldsMut<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [f64]);

/// One row of the output fields with its index: (y, ((ρ, u_x), u_y)).
type RowOut<'a> = (usize, ((&'a mut [f64], &'a mut [f64]), &'a mut [f64]));

/// Compute ρ and u of all interior cells, including the half-force shift of `forcing`.
pub fn compute(pops: &Populations, forcing: Forcing<'_>, out: &mut Fields) {
    let n = pops.nx() * pops.ny();
    out.rho.resize(n, 0.0);
    out.ux.resize(n, 0.0);
    out.uy.resize(n, 0.0);
    compute_rows_into(
        pops,
        forcing,
        (&mut out.rho, &mut out.ux, &mut out.uy),
        0,
        None,
    );
}

/// As [`compute`], for the cells of `spans` only (all with `None`; the other cells keep
/// whatever they held), into row-major arrays (ρ, u_x, u_y) that hold `first_row` other
/// rows before the slab's (e.g. the halo rows of an IBM window): interior row y goes to
/// row `first_row + y`. Panics if the arrays are too short. The immersed boundary needs
/// ρ and u* only near the particles: computing every cell each step cost as much as the
/// stream–collide sweep.
pub fn compute_rows_into(
    pops: &Populations,
    forcing: Forcing<'_>,
    out: FieldsMut<'_>,
    first_row: usize,
    spans: Option<&RowSpans>,
) {
    rows_into(pops, forcing, out, first_row, spans, None);
}

/// [`compute_rows_into`] of the cells of `spans` except those `formed` holds (the spans
/// and rows of a sweep's [`crate::lbm::NextMoments`]: in each row marked there, the
/// formed cells of its spans), which keep their values.
pub fn compute_rows_into_except(
    pops: &Populations,
    forcing: Forcing<'_>,
    out: FieldsMut<'_>,
    first_row: usize,
    spans: &RowSpans,
    formed: Option<(&RowSpans, &[bool])>,
) {
    rows_into(pops, forcing, out, first_row, Some(spans), formed);
}

/// The cells `[a, b)` of a span `[x0, x1)` that a sweep forms for the next step
/// ([`crate::lbm::NextMoments`]): all but the first and last column of the row, which
/// pull from the halo (filled only at the next step).
pub(crate) fn formed_cells(x0: usize, x1: usize, nx: usize) -> (usize, usize) {
    (x0.max(1), x1.min(nx.saturating_sub(1)))
}

/// The pass of [`compute_rows_into`] and [`compute_rows_into_except`].
fn rows_into(
    pops: &Populations,
    forcing: Forcing<'_>,
    out: FieldsMut<'_>,
    first_row: usize,
    spans: Option<&RowSpans>,
    formed: Option<(&RowSpans, &[bool])>,
) {
    crate::with_slot!(pops, S => rows_into_of::<S>(pops, forcing, out, first_row, spans, formed))
}

/// [`rows_into`] for the element type `S` of the planes.
fn rows_into_of<S: Slot>(
    pops: &Populations,
    forcing: Forcing<'_>,
    (rho, ux, uy): FieldsMut<'_>,
    first_row: usize,
    spans: Option<&RowSpans>,
    formed: Option<(&RowSpans, &[bool])>,
) {
    let (nx, ny) = (pops.nx(), pops.ny());
    let range = first_row * nx..(first_row + ny) * nx;
    let (rho, ux, uy) = (
        &mut rho[range.clone()],
        &mut ux[range.clone()],
        &mut uy[range],
    );
    let (g, field) = match forcing {
        Forcing::None => ([0.0; 2], None),
        Forcing::Uniform(g) => (g, None),
        Forcing::Field {
            uniform, fx, fy, ..
        } => (uniform, Some((fx, fy))),
    };
    let row = |(y, ((r, ux), uy)): RowOut<'_>| {
        let src = pops.pre_rows::<S>(y);
        let whole = [(0, nx)];
        let pre = match formed {
            Some((pre, done)) if done.get(y).copied().unwrap_or(false) => pre.row(y),
            _ => &[],
        };
        for &(x0, x1) in spans.map_or(&whole[..], |s| s.row(y)) {
            // The cells of [x0, x1) not formed already, left to right.
            let mut x = x0;
            for &(a, b) in pre {
                let (a, b) = formed_cells(a, b, nx);
                if a >= b || b <= x {
                    continue;
                }
                if a >= x1 {
                    break;
                }
                if a > x {
                    row_span(&src, g, field, nx, y, x, a, r, ux, uy);
                }
                x = b;
                if x >= x1 {
                    break;
                }
            }
            if x < x1 {
                row_span(&src, g, field, nx, y, x, x1, r, ux, uy);
            }
        }
    };
    // One thread: stay on the caller (see `stream::sweep`).
    if rayon::current_num_threads() == 1 {
        rho.chunks_mut(nx)
            .zip(ux.chunks_mut(nx))
            .zip(uy.chunks_mut(nx))
            .enumerate()
            .for_each(row);
    } else {
        rho.par_chunks_mut(nx)
            .zip(ux.par_chunks_mut(nx))
            .zip(uy.par_chunks_mut(nx))
            .enumerate()
            .for_each(row);
    }
}

/// ρ and u of the cells `x0..x1` of interior row y into `r`, `ux`, `uy` (that row of the
/// output), with the uniform force `g` plus the field's value at each cell; `rows[q][x]`
/// is the pre-collision f_q of cell (x, y) ([`Populations::pre_rows`]).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn row_span<S: Slot>(
    rows: &[&[S]; Q],
    g: [f64; 2],
    field: Option<(&[f64], &[f64])>,
    nx: usize,
    y: usize,
    x0: usize,
    x1: usize,
    r: &mut [f64],
    ux: &mut [f64],
    uy: &mut [f64],
) {
    let src: [&[S]; Q] = std::array::from_fn(|q| &rows[q][x0..x1]);
    let (r, ux, uy) = (&mut r[x0..x1], &mut ux[x0..x1], &mut uy[x0..x1]);
    match field {
        Some((ffx, ffy)) => {
            let (a, b) = (y * nx + x0, y * nx + x1);
            span_moments::<S, true>(src, g, &ffx[a..b], &ffy[a..b], r, ux, uy);
        }
        None => span_moments::<S, false>(src, g, &[], &[], r, ux, uy),
    }
}

/// ρ, u of one span: `s[q][k]` the pulled populations of its cell k, `g` the uniform force
/// plus (`FIELD`) `fx[k]`, `fy[k]`; u = (Σ f c + F/2)/ρ. Σ f_i, Σ f_i c_ix and Σ f_i c_iy
/// are written out without the zero terms (a loop over c_i multiplied and added zeros the
/// compiler must keep: half the pass's arithmetic) — the same sums in the same order, so
/// the same bits for non-zero populations. The slices are separate arguments of equal
/// length, not inlined, so the loop vectorises (as [`crate::lbm::stream`]'s row kernel).
#[inline(never)]
fn span_moments<S: Slot, const FIELD: bool>(
    s: [&[S]; Q],
    g: [f64; 2],
    fx: &[f64],
    fy: &[f64],
    r: &mut [f64],
    ux: &mut [f64],
    uy: &mut [f64],
) {
    let n = r.len();
    let [s0, s1, s2, s3, s4, s5, s6, s7, s8] = s.map(|s| &s[..n]);
    let (ux, uy) = (&mut ux[..n], &mut uy[..n]);
    let (fx, fy) = if FIELD {
        (&fx[..n], &fy[..n])
    } else {
        (fx, fy)
    };
    for k in 0..n {
        let [f0, f1, f2, f3, f4, f5, f6, f7, f8] = [
            s0[k].load(0),
            s1[k].load(1),
            s2[k].load(2),
            s3[k].load(3),
            s4[k].load(4),
            s5[k].load(5),
            s6[k].load(6),
            s7[k].load(7),
            s8[k].load(8),
        ];
        let rho = f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8;
        let jx = f1 - f3 + f5 - f6 - f7 + f8;
        let jy = f2 - f4 + f5 + f6 - f7 - f8;
        let (gx, gy) = if FIELD {
            (g[0] + fx[k], g[1] + fy[k])
        } else {
            (g[0], g[1])
        };
        r[k] = rho;
        ux[k] = (jx + 0.5 * gx) / rho;
        uy[k] = (jy + 0.5 * gy) / rho;
    }
}

/// Mass Σ_x Σ_i f_i^*(x) of each interior row of the current lattice (row order), each row
/// summed in a fixed order so the result does not depend on the thread count or the
/// decomposition (see [`crate::parallel::ordered_row_sum`]).
pub fn row_masses(pops: &Populations) -> Vec<f64> {
    crate::with_slot!(pops, S => row_masses_of::<S>(pops))
}

/// [`row_masses`] for the element type `S` of the planes.
fn row_masses_of<S: Slot>(pops: &Populations) -> Vec<f64> {
    let (nx, ny) = (pops.nx(), pops.ny());
    (0..ny)
        .into_par_iter()
        .map(|y| {
            let rows: [&[S]; Q] = std::array::from_fn(|q| pops.post_row::<S>(q, y as isize));
            let mut s = 0.0;
            for x in 0..nx {
                for (q, row) in rows.iter().enumerate() {
                    s += row[x].load(q);
                }
            }
            s
        })
        .collect()
}

/// Initialise the current lattice so that the pulled (pre-collision) state of every
/// interior cell is the equilibrium of `init(x, y) = (ρ, u_x, u_y)` (lattice units, global
/// cell coordinates of cell centres): f_i^*(x) = f_i^eq(init(x + c_i)).
pub fn initialise(pops: &mut Populations, y0: usize, init: impl Fn(f64, f64) -> (f64, f64, f64)) {
    let (nx, ny) = (pops.nx() as isize, pops.ny() as isize);
    for y in -1..=ny {
        for x in -1..=nx {
            for q in 0..Q {
                let px = (x + CX[q] as isize) as f64;
                let py = (y + y0 as isize + CY[q] as isize) as f64;
                let (rho, ux, uy) = init(px, py);
                pops.set(q, x, y, equilibrium(q, rho, ux, uy));
            }
        }
    }
}

/// Vorticity ω_z = ∂u_y/∂x − ∂u_x/∂y (1/s) of the rows `u` (SI velocities interleaved
/// (u_x, u_y), `rows × nx` cells, row-major) with cell spacing `h` (m): second-order central
/// differences, (u(i+1) − u(i−1))/(2h); across the x ends periodic wrap when `periodic_x`,
/// else one-sided first-order differences; along y the row `below` / `above` the block
/// (interleaved, `nx` cells; the neighbour slab's or the periodic image's) where given, else
/// one-sided differences (a wall or the domain's end). A single cell along an axis has no
/// derivative along it (0).
pub fn vorticity(
    u: &[f64],
    nx: usize,
    h: f64,
    periodic_x: bool,
    below: Option<&[f64]>,
    above: Option<&[f64]>,
) -> Vec<f64> {
    assert_eq!(u.len() % (2 * nx.max(1)), 0, "u holds whole rows");
    let rows = u.len() / (2 * nx.max(1));
    let at = |j: isize, i: usize, c: usize| -> Option<f64> {
        if j < 0 {
            below.map(|b| b[2 * i + c])
        } else if j as usize >= rows {
            above.map(|a| a[2 * i + c])
        } else {
            Some(u[(j as usize * nx + i) * 2 + c])
        }
    };
    let mut out = vec![0.0; rows * nx];
    for j in 0..rows {
        for i in 0..nx {
            // ∂u_y/∂x
            let (l, r, dl) = if nx == 1 {
                (i, i, 0.0)
            } else if i > 0 && i + 1 < nx {
                (i - 1, i + 1, 2.0)
            } else if periodic_x {
                ((i + nx - 1) % nx, (i + 1) % nx, 2.0)
            } else if i == 0 {
                (0, 1, 1.0)
            } else {
                (nx - 2, nx - 1, 1.0)
            };
            let duy_dx = if dl > 0.0 {
                (u[(j * nx + r) * 2 + 1] - u[(j * nx + l) * 2 + 1]) / (dl * h)
            } else {
                0.0
            };
            // ∂u_x/∂y
            let jj = j as isize;
            let dux_dy = match (at(jj - 1, i, 0), at(jj + 1, i, 0)) {
                (Some(d), Some(t)) => (t - d) / (2.0 * h),
                (None, Some(t)) => (t - u[(j * nx + i) * 2]) / h,
                (Some(d), None) => (u[(j * nx + i) * 2] - d) / h,
                (None, None) => 0.0,
            };
            out[j * nx + i] = duy_dx - dux_dy;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::vorticity;

    /// u = (γ y, β x): ω_z = β − γ everywhere, exactly (central and one-sided differences
    /// are exact for linear fields), and a block split in two with the neighbour rows given
    /// gives the whole block's bits.
    #[test]
    fn vorticity_of_a_linear_field_and_of_a_split_block() {
        let (nx, ny, h, gamma, beta) = (7, 6, 0.5, 3.0, -1.25);
        let mut u = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                u.push(gamma * (j as f64 + 0.5) * h);
                u.push(beta * (i as f64 + 0.5) * h);
            }
        }
        let w = vorticity(&u, nx, h, false, None, None);
        for v in &w {
            assert!((v - (beta - gamma)).abs() < 1e-12, "{v}");
        }
        let cut = 2 * nx * 4;
        let (lo, hi) = u.split_at(cut);
        let a = vorticity(lo, nx, h, false, None, Some(&hi[..2 * nx]));
        let b = vorticity(hi, nx, h, false, Some(&lo[cut - 2 * nx..]), None);
        let joined: Vec<u64> = a.iter().chain(&b).map(|v| v.to_bits()).collect();
        let whole: Vec<u64> = w.iter().map(|v| v.to_bits()).collect();
        assert_eq!(joined, whole);
    }

    /// Taylor–Green u = U (sin kx cos ky, −cos kx sin ky), periodic in x, the y ends given
    /// as the periodic images: ω = 2 U k sin kx sin ky; central differences are second
    /// order, |error| ≤ U k (kh)²/3 (Taylor remainder of both derivatives) everywhere.
    #[test]
    fn vorticity_of_a_taylor_green_field_is_second_order() {
        let n = 32;
        let h = 1.0 / n as f64;
        let k = 2.0 * std::f64::consts::PI;
        let vel = |i: usize, j: usize| {
            let (x, y) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
            [
                (k * x).sin() * (k * y).cos(),
                -(k * x).cos() * (k * y).sin(),
            ]
        };
        let mut u = Vec::new();
        for j in 0..n {
            for i in 0..n {
                u.extend_from_slice(&vel(i, j));
            }
        }
        let below: Vec<f64> = (0..n).flat_map(|i| vel(i, n - 1)).collect();
        let above: Vec<f64> = (0..n).flat_map(|i| vel(i, 0)).collect();
        let w = vorticity(&u, n, h, true, Some(&below), Some(&above));
        let bound = k * (k * h).powi(2) / 3.0;
        for j in 0..n {
            for i in 0..n {
                let (x, y) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
                let exact = 2.0 * k * (k * x).sin() * (k * y).sin();
                assert!((w[j * n + i] - exact).abs() <= bound, "({i}, {j})");
            }
        }
    }
}
