//! Open boundaries run end to end through the binary: a parabolic velocity inlet and a
//! pressure outlet (anti-bounce-back) reach the analytic plane Poiseuille state with the
//! flux the inlet prescribes, and a ramped inlet feeds exactly the mass its ramp says.
//!
//! Boundary rules (src/lbm/boundary.rs): the velocity inlet is bounce-back with the wall's
//! momentum, f_i(g) = f_ī*(t) + 6 w_i ρ₀ c_i·u_w with ρ₀ = 1 (Krüger et al. 2017,
//! Eq. 5.27), u_w taken at the point where the link crosses the side; the pressure outlet
//! is anti-bounce-back with ρ_w (Krüger et al. Eq. 5.53). Lattice units below (h = Δt = 1).

mod common;
use common::*;

use std::sync::OnceLock;

/// Lattice momentum ρu_x of every cell of a snapshot, row-major ny × nx, from the SI
/// fields (u in m/s, so divide by the lattice speed c = h/Δt; ρ in kg/m³ with the
/// case's ρ = 1, i.e. the lattice density).
fn momentum_x(s: &Snapshot, c: f64) -> Vec<f64> {
    (0..s.nx * s.ny)
        .map(|k| s.rho[k] * s.u[2 * k] / c)
        .collect()
}

/// cases/channel.toml shortened to 110 × 41 cells (lx = 11 mm) and run to t = 0.1 s
/// (100 000 steps of Δt = (τ − ½) h²/(3ν) = 1e-6 s): returns the last snapshot.
///
/// Why this long: the start-up transient of the open channel decays slowly (its column
/// fluxes deviate from the steady value by 1.4e-5, 2.8e-7, 5.3e-9, 1.0e-10 at 25 000,
/// 50 000, 75 000, 100 000 steps, measured). On the full 220-cell channel it decays at
/// about e^(−1) per 16 000 steps, and at the case's t = 0.05 s (50 000 steps) the fields
/// still carry ~1e-6 of it: that is why a previous version of this check, on the
/// unshortened case run to its end, missed in the wall rows by 7.1e-7 against a 6.6e-7
/// bound. It was not converged, and it compared with the cell-sampled parabola of
/// amplitude U, which is not the developed profile (see
/// [`developed_amplitude`]).
/// Run once for all tests of this file (they read the same state).
fn converged_channel() -> &'static Snapshot {
    static RUN: OnceLock<Snapshot> = OnceLock::new();
    RUN.get_or_init(run_converged_channel)
}

fn run_converged_channel() -> Snapshot {
    let d = scratch("open-channel");
    let out = d.join("out");
    let o = polylbm(
        &[
            "run",
            case("channel.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "domain.lx=0.011",
            "--set",
            "time.end=0.1",
            "--set",
            "output.interval=0.1",
        ],
        2,
    );
    assert_ok(&o);
    let step = last_step(&out);
    assert_eq!(step, 100_000);
    read_fields(&out, step)
}

/// Lattice speed h/Δt of cases/channel.toml: h = 1e-4 m, Δt = (0.8 − ½)(1e-4)²/(3·1e-3)
/// = 1e-6 s.
const C_CHANNEL: f64 = 100.0;
/// Inlet centre velocity of cases/channel.toml in lattice units: 0.3 m/s / c.
const U_INLET: f64 = 0.003;
/// Lattice viscosity ν = (τ − ½)/3 of cases/channel.toml (τ = 0.8).
const NU: f64 = 0.1;

/// The mass the parabolic inlet feeds per step into a channel of `n` rows, with centre
/// velocity `u`: row j receives 6 u_w (w_1 at the row's centre s = (j + ½)/n, w_5 and w_8
/// at its edges s = j/n and (j + 1)/n), u_w(s) = 4u s(1 − s); summed,
/// 4u/n² [⅔ Σ_j (j + ½)(n − j − ½) + ⅓ Σ_k k(n − k)] = 4u/n² [⅔(n³/6 + n/12) + ⅓(n³ − n)/6]
/// = ⅔ n u exactly. (The corner links, overridden by the walls, carry u_w(0) = u_w(1) = 0.)
fn inlet_flux(n: usize, u: f64) -> f64 {
    2.0 * n as f64 * u / 3.0
}

/// Amplitude U' of the developed profile 4U' s(1 − s) at the cell centres: TRT with
/// Λ = 3/16 and half-way bounce-back walls carry a parabola exactly (Ginzburg et al.,
/// Commun. Comput. Phys. 3 (2008) 427), and in the steady state each column carries the
/// inlet's mass flux, so U' Σ_j 4 s_j(1 − s_j) = U'(⅔ n + 1/(3n)) = ⅔ n U:
/// U' = U / (1 + 1/(2n²)) (3e-4 below U for n = 41).
fn developed_amplitude(n: usize, u: f64) -> f64 {
    u / (1.0 + 1.0 / (2.0 * (n * n) as f64))
}

#[test]
fn channel_with_velocity_inlet_and_pressure_outlet_carries_the_inlet_flux_in_every_column() {
    let s = converged_channel();
    let (nx, ny) = (s.nx, s.ny);
    assert_eq!((nx, ny), (110, 41));
    let j = momentum_x(s, C_CHANNEL);
    let q = inlet_flux(ny, U_INLET);
    // Σ_rows ρu_x of a column is the mean of the mass fluxes across its two faces
    // (pull streaming, bounce-back at the walls returns diagonals within the column), so
    // in the steady state it equals the inlet's ⅔ n U in every column, the outlet's too.
    // Bound 1e-8: the transient left at 100 000 steps is 1.0e-10 (measured, see
    // `converged_channel`); the cell-sampled Σ 4U s(1 − s) = q + U/(3n) = q + 2.4e-5
    // is excluded by 2400 bounds.
    for i in 0..nx {
        let col: f64 = (0..ny).map(|r| j[r * nx + i]).sum();
        assert!(
            (col - q).abs() < 1e-8,
            "column {i}: flux {col:.12e}, the inlet's ⅔ n U = {q:.12e}"
        );
    }
}

#[test]
fn channel_with_velocity_inlet_reaches_the_poiseuille_profile_and_pressure_gradient() {
    let s = converged_channel();
    let (nx, ny) = (s.nx, s.ny);
    let j = momentum_x(s, C_CHANNEL);
    let up = developed_amplitude(ny, U_INLET);
    let parabola = |r: usize, amp: f64| {
        let y = (r as f64 + 0.5) / ny as f64;
        4.0 * amp * y * (1.0 - y)
    };
    // Inlet row (column 0): the inlet prescribes the momentum ρ₀u_w (ρ₀ = 1, not the local
    // ρ ≈ 1 + 9e-4, so compare ρu, not u) on its links; the first row carries the
    // transition from that parabola of amplitude U to the developed one of amplitude U',
    // so it lies within U − U' ≈ U/(2n²) = 8.9e-7 of the prescribed parabola
    // (measured 6.5e-7).
    let inlet_bound = U_INLET - up;
    for r in 0..ny {
        let e = j[r * nx] - parabola(r, U_INLET);
        assert!(
            e.abs() <= inlet_bound,
            "inlet row, row {r}: ρu − 4U s(1 − s) = {e:e}, bound U − U' = {inlet_bound:e}"
        );
    }
    // Developed flow (columns 30–40): the parabola of amplitude U' in every row, the wall
    // rows included. The inlet's transition decays downstream (max |ρu − 4U' s(1 − s)|/U'
    // = 4.3e-5 at column 15, 6.6e-6 at 25, 2.1e-6 at 29, measured); beyond it the scheme
    // is exact for incompressible Poiseuille flow and the residual (0.5–1.7e-6 U' over
    // columns 30–40, measured) is the weak compressibility (ρ falls by 4.7e-4 along the
    // channel). Bound 1e-5 U' = 3e-8; the amplitude U of the prescribed parabola is
    // excluded by 30 bounds.
    for i in 30..=40 {
        for r in 0..ny {
            let e = j[r * nx + i] - parabola(r, up);
            assert!(
                e.abs() <= 1e-5 * up,
                "column {i}, row {r}: ρu − 4U' s(1 − s) = {e:e}"
            );
        }
    }
    // Pressure gradient of plane Poiseuille flow: dp/dx = −8 ρ ν U'/H², i.e.
    // dρ/dx = −3 · 8 ν U'/n² (p = ρ/3), fitted over columns 20–40 on the row means.
    // Bound 1e-4 relative (measured 1.1e-5: the weak compressibility again).
    let mean = |i: usize| (0..ny).map(|r| s.rho[r * nx + i]).sum::<f64>() / ny as f64;
    let xs: Vec<f64> = (20..=40).map(|i| i as f64 + 0.5).collect();
    let ys: Vec<f64> = (20..=40).map(mean).collect();
    let slope = fit_slope(&xs, &ys);
    let want = -3.0 * 8.0 * NU * up / (ny * ny) as f64;
    assert!(
        ((slope - want) / want).abs() < 1e-4,
        "dρ/dx = {slope:e}, Poiseuille {want:e}"
    );
}

/// Least-squares slope of y(x).
fn fit_slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

#[test]
fn pressure_outlet_holds_the_prescribed_density_at_the_outlet_row() {
    let s = converged_channel();
    let (nx, ny) = (s.nx, s.ny);
    let up = developed_amplitude(ny, U_INLET);
    // Prescribed: pressure 0 Pa, ρ_w = 1. Anti-bounce-back imposes ρ_w at the boundary
    // plane x = nx, half a cell beyond the last column's centres, so the last column's
    // mean density is ρ_w + ½|dρ/dx| (|dρ/dx| = 24 ν U'/n² = 4.3e-6) plus the scheme's
    // own defect: anti-bounce-back reflects the shear part of the non-equilibrium
    // populations with the wrong sign (the rule keeps only the equilibrium's even part),
    // which disturbs the last columns of a sheared flow (measured: the row means of the
    // last column sit 4.6e-6 above ρ_w, 0.6 |dρ/dx| beyond the half-cell offset).
    // Bound 2 |dρ/dx| = 8.6e-6: half a cell for the offset and 1.5 cells for the defect;
    // a density off by the whole channel drop (4.7e-4) or a wrong sign of ρ_w − 1 fails.
    let grad = 3.0 * 8.0 * NU * up / (ny * ny) as f64;
    let mean = (0..ny).map(|r| s.rho[r * nx + nx - 1]).sum::<f64>() / ny as f64;
    assert!(
        (mean - 1.0).abs() <= 2.0 * grad,
        "outlet column: mean ρ − ρ_w = {:e}, bound 2 |dρ/dx| = {:e}",
        mean - 1.0,
        2.0 * grad
    );
    assert!(
        mean - 1.0 > 0.0,
        "the last column lies upstream of the outlet plane: ρ̄ − ρ_w must be > 0"
    );
}

// ---------------------------------------------------------------------------------------
// Ramped inlet in a closed box.
// ---------------------------------------------------------------------------------------

/// A closed 40 × 20 box (walls right, bottom, top) fed through its left side by a uniform
/// inlet of 0.05 (lattice) ramped over 30 steps, run 50 steps with fields every step.
const RAMPED_BOX: &str = r#"
name = "ramped_box"
[domain]
lx = 0.004
ly = 0.002
h = 1.0e-4
[fluid]
rho = 1.0
nu = 1.0e-5
tau = 0.8
[boundary]
left = { type = "velocity_inlet", velocity = [0.05, 0.0], ramp = 0.003 }
right = { type = "wall" }
bottom = { type = "wall" }
top = { type = "wall" }
[time]
end = 0.005
[output]
interval = 0.0001
"#;

/// Inlet velocity and ramp of [`RAMPED_BOX`] in lattice units: Δt = 0.3 h²/(3ν) = 1e-4 s,
/// c = h/Δt = 1 m/s; ramp 0.003 s = 30 steps.
const BOX_U: f64 = 0.05;
const BOX_RAMP: f64 = 30.0;
const BOX_NY: usize = 20;

/// The inflow of step n (1-based): the inlet at step n acts with u·a(n),
/// a(n) = ½(1 − cos(π n/N)) for n < N, 1 after (src/lbm/boundary.rs `Side::at_step`,
/// the case file's u·½(1 − cos(π t/ramp)) at t = n Δt, the time the populations it feeds
/// belong to). Each row receives 6 (w_1 + w_5 + w_8) u = u, except the bottom and top
/// rows, whose corner link (from the halo corner) is the wall's: ny − 2·(6/36) = ny − ⅓
/// rows' worth.
fn box_inflow(n: u64) -> f64 {
    let a = if (n as f64) < BOX_RAMP {
        0.5 * (1.0 - (std::f64::consts::PI * n as f64 / BOX_RAMP).cos())
    } else {
        1.0
    };
    (BOX_NY as f64 - 1.0 / 3.0) * BOX_U * a
}

#[test]
fn ramped_inlet_feeds_the_closed_box_exactly_the_mass_of_its_ramp() {
    let (o, out) = run_case_text("ramped-box", RAMPED_BOX, &[], 1);
    assert_ok(&o);
    let (nx, ny) = (40usize, BOX_NY);
    let m0 = (nx * ny) as f64; // ρ = 1 at rest everywhere at t = 0
                               // The state at step 50 (the checkpoint's populations f*(x, t_50)): the initial mass
                               // plus the inflow of steps 1..=50. Round-off bound 1e-10: a sum of 800 cells' mass
                               // ≈ 800 errs by at most 800 · ε · 800 ≈ 7e-11, the 50 steps' additions by less;
                               // measured 1.7e-12. One step's inflow is ≈ 1.
    let ck = out.join(polylbm::io::checkpoint::checkpoint_file_name(50));
    let mut r = polylbm::io::H5Reader::open_serial(&ck).unwrap_or_else(|e| panic!("{e}"));
    let mass: f64 = r.read_all::<f64>("populations").unwrap().iter().sum();
    let want: f64 = m0 + (1..=50).map(box_inflow).sum::<f64>();
    assert!(
        (mass - want).abs() < 1e-10,
        "mass at step 50: {mass:.12} , initial + Σ_n (n_y − ⅓) u a(n) = {want:.12}"
    );
    // The naive n_y Σ_n u a(n) overestimates by ⅓ row per step, and the inflow of step 51
    // is not yet in: the checkpoint tells them apart.
    let naive: f64 =
        m0 + (1..=50).map(box_inflow).sum::<f64>() * ny as f64 / (ny as f64 - 1.0 / 3.0);
    assert!((mass - naive).abs() > 1e3 * 1e-10);
    // The fields written at step s are the moments of the pre-collision state of step
    // s + 1 (src/lbm/macroscopic.rs: f_i(x) = f_i*(x − c_i) after the halo is filled
    // for the next step), so their mass includes the inflow of step s + 1; step by step
    // the increments follow the ramp: M(s) − M(s − 1) = inflow(s + 1), to the same
    // round-off bound.
    let field_mass = |s: u64| read_fields(&out, s).rho.iter().sum::<f64>();
    let mut prev = field_mass(0);
    assert!(
        (prev - (m0 + box_inflow(1))).abs() < 1e-10,
        "fields at step 0: {prev}"
    );
    for s in 1..=50 {
        let m = field_mass(s);
        let d = m - prev;
        assert!(
            (d - box_inflow(s + 1)).abs() < 1e-10,
            "mass increment of the fields at step {s}: {d:e}, inflow of step {}: {:e}",
            s + 1,
            box_inflow(s + 1)
        );
        prev = m;
    }
}
