//! Interpolation, spreading and (multi-)direct forcing on one block of rows: exactness for
//! linear fields, conservation of force and torque, adjointness, slip reduction, and the
//! errors a caller can provoke.

use polylbm::ibm::{
    closed_curve_arc_lengths, direct_forcing, particle_loads, DeltaKernel, Grid, IbmError,
    MarkerSet, MultiDirectForcing, Rows, Slab, StencilPlan, WindowFields,
};
use proptest::prelude::*;

fn walls(nx: usize, ny: usize) -> Grid {
    Grid {
        nx,
        ny,
        periodic_x: false,
        periodic_y: false,
    }
}

fn periodic(nx: usize, ny: usize) -> Grid {
    Grid {
        nx,
        ny,
        periodic_x: true,
        periodic_y: true,
    }
}

fn circle(centre: [f64; 2], radius: f64, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]
        })
        .collect()
}

fn set_of(points: &[[f64; 2]], vel: [f64; 2], ds: &[f64]) -> MarkerSet {
    let mut m = MarkerSet::new();
    m.push_particle(0, [0.0; 2], points, &vec![vel; points.len()], ds)
        .unwrap();
    m
}

fn cell_centre(i: usize, j: usize) -> [f64; 2] {
    [i as f64 + 0.5, j as f64 + 0.5]
}

#[test]
fn interpolation_of_a_linear_field_is_exact() {
    let g = walls(30, 26);
    let slab = Slab::single(g, 0);
    let lin = |p: [f64; 2]| {
        [
            0.3 + 0.02 * p[0] - 0.01 * p[1],
            -0.1 + 0.005 * p[0] + 0.03 * p[1],
        ]
    };
    let mut ux = vec![0.0; g.nx * g.ny];
    let mut uy = ux.clone();
    for j in 0..g.ny {
        for i in 0..g.nx {
            let v = lin(cell_centre(i, j));
            ux[j * g.nx + i] = v[0];
            uy[j * g.nx + i] = v[1];
        }
    }
    let pts: Vec<[f64; 2]> = (0..200)
        .map(|k| [3.0 + 0.1173 * k as f64, 4.0 + 0.0871 * k as f64])
        .collect();
    let m = set_of(&pts, [0.0; 2], &vec![1.0; pts.len()]);
    for kernel in DeltaKernel::ALL {
        let plan = StencilPlan::new(slab, kernel, &m).unwrap();
        assert_eq!(plan.len(), pts.len());
        let mut out = vec![[0.0; 2]; plan.len()];
        plan.interpolate(&ux, &uy, &mut out).unwrap();
        for (b, u) in out.iter().enumerate() {
            let e = lin(pts[b]);
            assert!(
                (u[0] - e[0]).abs() < 1e-13 && (u[1] - e[1]).abs() < 1e-13,
                "{kernel:?} marker {b}: {u:?} vs {e:?}"
            );
        }
    }
}

/// Σ_x f and Σ_x (x − p) × f of a force field.
fn field_moments(g: &Grid, fx: &[f64], fy: &[f64], p: [f64; 2]) -> ([f64; 2], f64) {
    let (mut s, mut t) = ([0.0; 2], 0.0);
    for j in 0..g.ny {
        for i in 0..g.nx {
            let c = j * g.nx + i;
            let x = cell_centre(i, j);
            s[0] += fx[c];
            s[1] += fy[c];
            t += (x[0] - p[0]) * fy[c] - (x[1] - p[1]) * fx[c];
        }
    }
    (s, t)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Σ_x f(x) = Σ_b F_b s_b h and the torque about any point is kept (first moment).
    #[test]
    fn spread_conserves_force_and_torque(
        k in 0usize..3,
        pts in prop::collection::vec((4.0f64..36.0, 4.0f64..28.0), 1..40),
        fs in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, 0.2f64..2.0), 40),
        p in (-50.0f64..50.0, -50.0f64..50.0),
    ) {
        let kernel = DeltaKernel::ALL[k];
        let g = walls(40, 32);
        let pos: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let ds: Vec<f64> = fs.iter().take(pos.len()).map(|f| f.2).collect();
        let f: Vec<[f64; 2]> = fs.iter().take(pos.len()).map(|f| [f.0, f.1]).collect();
        let m = set_of(&pos, [0.0; 2], &ds);
        let plan = StencilPlan::new(Slab::single(g, 0), kernel, &m).unwrap();
        let mut fx = vec![0.0; g.nx * g.ny];
        let mut fy = fx.clone();
        plan.spread(&f, &mut fx, &mut fy).unwrap();
        let p = [p.0, p.1];
        let (s, t) = field_moments(&g, &fx, &fy, p);
        let (mut es, mut et) = ([0.0; 2], 0.0);
        for b in 0..pos.len() {
            let q = [f[b][0] * ds[b], f[b][1] * ds[b]];
            es[0] += q[0];
            es[1] += q[1];
            et += (pos[b][0] - p[0]) * q[1] - (pos[b][1] - p[1]) * q[0];
        }
        prop_assert!((s[0] - es[0]).abs() < 1e-12 && (s[1] - es[1]).abs() < 1e-12, "{s:?} vs {es:?}");
        prop_assert!((t - et).abs() < 1e-10, "torque {t} vs {et}");
        // The particle load is exactly minus the total spread force.
        let l = particle_loads(&m, &f).unwrap()[0];
        prop_assert!((l.force[0] + s[0]).abs() < 1e-12 && (l.force[1] + s[1]).abs() < 1e-12);
    }

    /// Spreading is the adjoint of interpolation: Σ_b U(X_b)·F_b s_b = Σ_x u(x)·f(x),
    /// so the IBM neither creates nor destroys power in the exchange.
    #[test]
    fn spread_is_adjoint_of_interpolate(
        k in 0usize..3,
        seed in 0u64..1000,
        pts in prop::collection::vec((0.0f64..24.0, 0.0f64..20.0), 1..30),
    ) {
        let kernel = DeltaKernel::ALL[k];
        let g = periodic(24, 20);
        let n = g.nx * g.ny;
        let h = |c: u64| ((c.wrapping_mul(6364136223846793005).wrapping_add(seed.wrapping_mul(1442695040888963407))) >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        let ux: Vec<f64> = (0..n as u64).map(h).collect();
        let uy: Vec<f64> = (0..n as u64).map(|c| h(c + 7919)).collect();
        let pos: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let ds: Vec<f64> = (0..pos.len()).map(|b| 0.5 + h(b as u64 + 31).abs()).collect();
        let f: Vec<[f64; 2]> = (0..pos.len()).map(|b| [h(b as u64 + 101), h(b as u64 + 211)]).collect();
        let m = set_of(&pos, [0.0; 2], &ds);
        let plan = StencilPlan::new(Slab::single(g, 0), kernel, &m).unwrap();
        let mut u = vec![[0.0; 2]; pos.len()];
        plan.interpolate(&ux, &uy, &mut u).unwrap();
        let mut fx = vec![0.0; n];
        let mut fy = vec![0.0; n];
        plan.spread(&f, &mut fx, &mut fy).unwrap();
        let lag: f64 = (0..pos.len()).map(|b| (u[b][0] * f[b][0] + u[b][1] * f[b][1]) * ds[b]).sum();
        let eul: f64 = (0..n).map(|c| ux[c] * fx[c] + uy[c] * fy[c]).sum();
        prop_assert!((lag - eul).abs() < 1e-12, "{lag} vs {eul}");
    }
}

#[test]
fn spread_conserves_force_across_periodic_sides() {
    // Markers straddling both periodic sides: Σ f is still Σ F_b s_b.
    let g = periodic(16, 12);
    let pos = circle([0.3, 11.8], 2.5, 20);
    let ds = closed_curve_arc_lengths(&pos);
    let m = set_of(&pos, [0.0; 2], &ds);
    for kernel in DeltaKernel::ALL {
        let plan = StencilPlan::new(Slab::single(g, 0), kernel, &m).unwrap();
        let f: Vec<[f64; 2]> = (0..pos.len()).map(|b| [1.0, b as f64 * 0.1]).collect();
        let mut fx = vec![0.0; g.nx * g.ny];
        let mut fy = fx.clone();
        plan.spread(&f, &mut fx, &mut fy).unwrap();
        let (s, _) = field_moments(&g, &fx, &fy, [0.0; 2]);
        let ex: f64 = (0..pos.len()).map(|b| f[b][0] * ds[b]).sum();
        let ey: f64 = (0..pos.len()).map(|b| f[b][1] * ds[b]).sum();
        assert!(
            (s[0] - ex).abs() < 1e-12 && (s[1] - ey).abs() < 1e-12,
            "{kernel:?}"
        );
    }
}

#[test]
fn periodic_image_of_a_particle_gives_the_same_field() {
    // A particle given with unwrapped positions one period up spreads the same field
    // (to round-off: the weights are computed from shifted coordinates).
    let g = periodic(16, 12);
    let a = circle([8.0, 1.0], 3.0, 24);
    let b: Vec<[f64; 2]> = a.iter().map(|p| [p[0] + 16.0, p[1] - 12.0]).collect();
    let ds = closed_curve_arc_lengths(&a);
    let f: Vec<[f64; 2]> = (0..a.len()).map(|k| [0.1 * k as f64, -1.0]).collect();
    for kernel in DeltaKernel::ALL {
        let mut out = Vec::new();
        for p in [&a, &b] {
            let plan =
                StencilPlan::new(Slab::single(g, 0), kernel, &set_of(p, [0.0; 2], &ds)).unwrap();
            let mut fx = vec![0.0; g.nx * g.ny];
            let mut fy = fx.clone();
            plan.spread(&f, &mut fx, &mut fy).unwrap();
            out.push((fx, fy));
        }
        for c in 0..g.nx * g.ny {
            assert!(
                (out[0].0[c] - out[1].0[c]).abs() < 1e-12,
                "{kernel:?} cell {c}"
            );
            assert!(
                (out[0].1[c] - out[1].1[c]).abs() < 1e-12,
                "{kernel:?} cell {c}"
            );
        }
    }
}

#[test]
fn near_a_wall_the_spread_force_falls_short_by_the_dropped_weight() {
    let g = walls(20, 20);
    let pos = vec![[10.2, 0.3], [0.1, 10.0], [10.0, 10.0]];
    let m = set_of(&pos, [0.0; 2], &[1.0; 3]);
    for kernel in DeltaKernel::ALL {
        let plan = StencilPlan::new(Slab::single(g, 0), kernel, &m).unwrap();
        assert!(plan.support_weight(0) < 1.0 && plan.support_weight(1) < 1.0);
        assert!((plan.support_weight(2) - 1.0).abs() < 1e-14);
        let f = vec![[1.0, 2.0]; 3];
        let mut fx = vec![0.0; g.nx * g.ny];
        let mut fy = fx.clone();
        plan.spread(&f, &mut fx, &mut fy).unwrap();
        let (s, _) = field_moments(&g, &fx, &fy, [0.0; 2]);
        let w: f64 = (0..3).map(|k| plan.support_weight(k)).sum();
        assert!(
            (s[0] - w).abs() < 1e-13 && (s[1] - 2.0 * w).abs() < 1e-13,
            "{kernel:?}"
        );
    }
}

#[test]
fn density_at_a_marker_is_not_lowered_by_a_wall() {
    let g = walls(12, 12);
    let rho = vec![1.03; 144];
    let m = set_of(&[[6.0, 0.2]], [0.0; 2], &[1.0]);
    for kernel in DeltaKernel::ALL {
        let plan = StencilPlan::new(Slab::single(g, 0), kernel, &m).unwrap();
        let mut r = [0.0];
        plan.interpolate_density(&rho, &mut r).unwrap();
        assert!((r[0] - 1.03).abs() < 1e-14, "{kernel:?}: {}", r[0]);
    }
}

/// A 24-marker circle of radius 6 at rest in a uniform stream, on one periodic block.
fn circle_in_stream(kernel: DeltaKernel, n_iter: usize) -> (MultiDirectForcing, Vec<f64>) {
    let g = periodic(48, 40);
    let pos = circle([20.3, 19.8], 6.0, 38);
    let ds = closed_curve_arc_lengths(&pos);
    let mut m = MarkerSet::new();
    m.push_rigid_particle(5, [20.3, 19.8], [0.0; 2], 0.0, &pos, &ds)
        .unwrap();
    let n = g.nx * g.ny;
    let (ux, uy, rho) = (vec![0.05; n], vec![0.01; n], vec![1.0; n]);
    let fields = WindowFields {
        ux: &ux,
        uy: &uy,
        rho: &rho,
    };
    let mut ibm = MultiDirectForcing::new();
    ibm.begin(Slab::single(g, 0), kernel, &m, fields).unwrap();
    let report = ibm
        .run(fields, n_iter, 0.0, |_, _| Ok::<(), IbmError>(()), |s| s)
        .unwrap();
    (ibm, report.slip)
}

#[test]
fn one_direct_forcing_step_reduces_the_slip_of_a_circle_in_a_stream() {
    for kernel in DeltaKernel::ALL {
        let (ibm, slip) = circle_in_stream(kernel, 1);
        let u0 = 0.05f64.hypot(0.01);
        assert!(
            (slip[0] - u0).abs() < 1e-15,
            "{kernel:?}: initial slip {}",
            slip[0]
        );
        assert!(slip[1] < 0.7 * slip[0], "{kernel:?}: {slip:?}");
        // The force on the particle points downstream.
        let (fx, _) = ibm.force_field();
        assert!(fx.iter().sum::<f64>() < 0.0);
    }
}

#[test]
fn multi_direct_forcing_reduces_the_max_slip_monotonically() {
    for kernel in DeltaKernel::ALL {
        let (_, slip) = circle_in_stream(kernel, 12);
        assert_eq!(slip.len(), 13);
        for w in slip.windows(2) {
            assert!(w[1] < w[0], "{kernel:?}: not monotone {slip:?}");
        }
        assert!(slip[12] < 0.1 * slip[0], "{kernel:?}: {slip:?}");
    }
}

#[test]
fn tolerance_stops_the_iterations_early() {
    let (_, full) = circle_in_stream(DeltaKernel::Roma3, 12);
    let g = periodic(48, 40);
    let pos = circle([20.3, 19.8], 6.0, 38);
    let ds = closed_curve_arc_lengths(&pos);
    let mut m = MarkerSet::new();
    m.push_rigid_particle(5, [20.3, 19.8], [0.0; 2], 0.0, &pos, &ds)
        .unwrap();
    let n = g.nx * g.ny;
    let (ux, uy, rho) = (vec![0.05; n], vec![0.01; n], vec![1.0; n]);
    let fields = WindowFields {
        ux: &ux,
        uy: &uy,
        rho: &rho,
    };
    let mut ibm = MultiDirectForcing::new();
    ibm.begin(Slab::single(g, 0), DeltaKernel::Roma3, &m, fields)
        .unwrap();
    let tol = 0.5 * (full[3] + full[4]);
    let r = ibm
        .run(fields, 12, tol, |_, _| Ok::<(), IbmError>(()), |s| s)
        .unwrap();
    assert_eq!(r.iterations, 4);
    assert!(r.slip[4] < tol);
}

#[test]
fn direct_forcing_is_eq_17() {
    assert_eq!(
        direct_forcing(1.5, [0.1, 0.0], [0.0, 0.2]),
        [0.30000000000000004, -0.6000000000000001]
    );
}

#[test]
fn too_narrow_halo_is_reported_with_the_width_needed() {
    let g = periodic(20, 30);
    let own = Rows::new(10, 10);
    // Markers just below the own rows whose stencils reach the deepest halo row.
    for (kernel, y) in [
        (DeltaKernel::TwoPoint, 9.9),
        (DeltaKernel::Roma3, 9.9),
        (DeltaKernel::Peskin4, 9.2),
    ] {
        let m = set_of(&[[10.0, y]], [0.0; 2], &[1.0]);
        let need = kernel.halo_rows();
        assert!(StencilPlan::new(Slab::new(g, own, need), kernel, &m).is_ok());
        let e = StencilPlan::new(Slab::new(g, own, need - 1), kernel, &m).unwrap_err();
        match e {
            IbmError::WindowTooSmall { halo, .. } => assert_eq!(halo, need),
            other => panic!("{kernel:?}: {other}"),
        }
        assert!(e.to_string().contains(&format!("at least {need} rows")));
    }
}

#[test]
fn wrong_lengths_and_call_order_are_errors() {
    let g = periodic(20, 20);
    let m = set_of(&[[10.0, 10.0]], [0.0; 2], &[1.0]);
    let v = vec![0.0; 400];
    let short = vec![0.0; 399];
    let mut ibm = MultiDirectForcing::new();
    let ok = WindowFields {
        ux: &v,
        uy: &v,
        rho: &v,
    };
    assert!(matches!(ibm.measure_slip(ok), Err(IbmError::Protocol(_))));
    let bad = WindowFields {
        ux: &v,
        uy: &short,
        rho: &v,
    };
    let slab = Slab::single(g, 0);
    assert!(matches!(
        ibm.begin(slab, DeltaKernel::TwoPoint, &m, bad),
        Err(IbmError::Length { .. })
    ));
    let rho = vec![1.0; 400];
    let ok = WindowFields {
        ux: &v,
        uy: &v,
        rho: &rho,
    };
    ibm.begin(slab, DeltaKernel::TwoPoint, &m, ok).unwrap();
    assert!(matches!(ibm.iterate_local(ok), Err(IbmError::Protocol(_))));
    assert!(matches!(
        StencilPlan::new(Slab::single(periodic(3, 20), 0), DeltaKernel::Peskin4, &m),
        Err(IbmError::GridTooSmall { .. })
    ));
}

#[test]
fn kernel_names_in_case_files() {
    for (k, s) in [
        (DeltaKernel::TwoPoint, "\"two_point\""),
        (DeltaKernel::Roma3, "\"roma3\""),
        (DeltaKernel::Peskin4, "\"peskin4\""),
    ] {
        assert_eq!(serde_json::to_string(&k).unwrap(), s);
        assert_eq!(serde_json::from_str::<DeltaKernel>(s).unwrap(), k);
    }
}

#[test]
fn reused_forcing_state_starts_each_step_from_zero() {
    // begin() zeroes only the rows the previous step touched (plus the halo rows): a
    // state reused after a step elsewhere must give exactly what a fresh one gives.
    let g = periodic(30, 40);
    let slab = Slab::new(g, Rows::new(10, 20), 3);
    let n = slab.window.ny * g.nx;
    let ux: Vec<f64> = (0..n).map(|c| 0.01 * (c as f64 * 0.37).sin()).collect();
    let uy: Vec<f64> = (0..n).map(|c| 0.01 * (c as f64 * 0.11).cos()).collect();
    let rho = vec![1.0; n];
    let fields = WindowFields {
        ux: &ux,
        uy: &uy,
        rho: &rho,
    };
    let disk = |c: [f64; 2]| {
        let pos = circle(c, 4.0, 26);
        let ds = closed_curve_arc_lengths(&pos);
        let mut m = MarkerSet::new();
        m.push_rigid_particle(1, c, [0.02, 0.0], 0.0, &pos, &ds)
            .unwrap();
        m
    };
    let step = |ibm: &mut MultiDirectForcing, m: &MarkerSet| {
        ibm.begin(slab, DeltaKernel::Peskin4, m, fields).unwrap();
        for _ in 0..2 {
            ibm.measure_slip(fields).unwrap();
            ibm.iterate_local(fields).unwrap();
            // A stand-in for the halo exchange: non-zero values in the halo rows.
            let rows = ibm.halo_rows();
            let (dx, dy) = ibm.correction_mut();
            for (k, _) in rows {
                dx[k * 30..(k + 1) * 30].fill(1e-3);
                dy[k * 30..(k + 1) * 30].fill(-1e-3);
            }
        }
        ibm.measure_slip(fields).unwrap();
        let (fx, fy) = ibm.force_field();
        let (dx, dy) = ibm.correction();
        (fx.to_vec(), fy.to_vec(), dx.to_vec(), dy.to_vec())
    };
    let (a, b) = (disk([12.0, 12.5]), disk([17.0, 24.0]));
    let mut reused = MultiDirectForcing::new();
    step(&mut reused, &a);
    let again = step(&mut reused, &b);
    let fresh = step(&mut MultiDirectForcing::new(), &b);
    let bits = |v: &Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&again.0), bits(&fresh.0));
    assert_eq!(bits(&again.1), bits(&fresh.1));
    assert_eq!(bits(&again.2), bits(&fresh.2));
    assert_eq!(bits(&again.3), bits(&fresh.3));
}

// ---------------------------------------------------------------------------------------
// The no-slip residual of direct forcing against its closed form.
//
// Derivation, from the scheme of src/ibm/forcing/mod.rs (lattice units, h = Δt = 1, ρ = 1
// everywhere so that ρ_b = ρ(x) = 1): with the slip S_b = U_b − Σ_x u(x) D_b(x), where
// D_b(x) = δ(x − X_b) δ(y − Y_b),
//   direct forcing (Eq. 17)       F_b = 2 ρ_b S_b,
//   spreading (Eqs. 15–16)        f(x) = Σ_b' F_b' D_b'(x) s_b' h,
//   Guo's half force              Δu(x) = f(x) / (2 ρ(x)),
// so the interpolated velocity at X_b changes by Σ_x Δu(x) D_b(x) h² = Σ_b' M_bb' S_b' with
//   M_bb' = s_b' h Σ_x D_b(x) D_b'(x) h²,
// and one pass maps the slip vector S to (I − M) S (the velocity field is linear in the
// forces, so iteration k gives (I − M)^k S⁰). For markers whose stencils do not overlap, M
// is diagonal and each marker's slip is multiplied by 1 − s_b h Σ_x D_b(x)² h² per pass.
// Halving the force of Eq. 17 (2ρ → ρ) turns the factor into 1 − g_b/2: the assertions
// below are to round-off, so such a change fails them by O(g_b S_b).
// ---------------------------------------------------------------------------------------

/// The stencil of a marker at `p` on a periodic `g`, computed here from the kernel's 1D
/// weight alone (cell (i, j) has its centre at (i + ½, j + ½)): (cell index, D(x − X_b)).
fn reference_stencil(g: &Grid, kernel: DeltaKernel, p: [f64; 2]) -> Vec<(usize, f64)> {
    let (i0, j0) = (p[0].floor() as isize, p[1].floor() as isize);
    let mut out = Vec::new();
    for dj in -3..=3 {
        for di in -3..=3 {
            let (i, j) = (i0 + di, j0 + dj);
            let w = kernel.weight(i as f64 + 0.5 - p[0]) * kernel.weight(j as f64 + 0.5 - p[1]);
            if w != 0.0 {
                let (iw, jw) = (
                    i.rem_euclid(g.nx as isize) as usize,
                    j.rem_euclid(g.ny as isize) as usize,
                );
                out.push((jw * g.nx + iw, w));
            }
        }
    }
    out
}

/// A smooth, non-uniform pre-IBM velocity u* on `g` (lattice units), so that the slips of
/// the markers differ.
fn wavy_field(g: &Grid) -> (Vec<f64>, Vec<f64>) {
    let n = g.nx * g.ny;
    let (mut ux, mut uy) = (vec![0.0; n], vec![0.0; n]);
    for j in 0..g.ny {
        for i in 0..g.nx {
            let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
            ux[j * g.nx + i] = 0.04 + 0.02 * (0.31 * x + 0.17 * y).sin();
            uy[j * g.nx + i] = -0.01 + 0.015 * (0.23 * x - 0.29 * y).cos();
        }
    }
    (ux, uy)
}

/// The max marker slip before each of `n_iter` passes and after the last, predicted by the
/// closed form S^{k+1} = (I − M) S^k with M computed from [`reference_stencil`].
fn predicted_slips(
    g: &Grid,
    kernel: DeltaKernel,
    pos: &[[f64; 2]],
    vel: &[[f64; 2]],
    ds: &[f64],
    (ux, uy): (&[f64], &[f64]),
    n_iter: usize,
) -> Vec<f64> {
    let st: Vec<_> = pos
        .iter()
        .map(|&p| reference_stencil(g, kernel, p))
        .collect();
    let n = pos.len();
    let mut m = vec![vec![0.0; n]; n];
    for b in 0..n {
        for c in 0..n {
            let overlap: f64 = st[b]
                .iter()
                .map(|&(cell, w)| {
                    st[c]
                        .iter()
                        .filter(|&&(k, _)| k == cell)
                        .map(|&(_, v)| w * v)
                        .sum::<f64>()
                })
                .sum();
            m[b][c] = ds[c] * overlap;
        }
    }
    let mut s: Vec<[f64; 2]> = (0..n)
        .map(|b| {
            let (mut a, mut c) = (0.0, 0.0);
            for &(cell, w) in &st[b] {
                a += ux[cell] * w;
                c += uy[cell] * w;
            }
            [vel[b][0] - a, vel[b][1] - c]
        })
        .collect();
    let max = |s: &[[f64; 2]]| s.iter().map(|v| v[0].hypot(v[1])).fold(0.0, f64::max);
    let mut out = vec![max(&s)];
    for _ in 0..n_iter {
        let next: Vec<[f64; 2]> = (0..n)
            .map(|b| {
                let (mut a, mut c) = (s[b][0], s[b][1]);
                for (k, sk) in s.iter().enumerate() {
                    a -= m[b][k] * sk[0];
                    c -= m[b][k] * sk[1];
                }
                [a, c]
            })
            .collect();
        s = next;
        out.push(max(&s));
    }
    out
}

/// `ForcingReport.slip` of `n_iter` passes of the real [`MultiDirectForcing`] on one
/// periodic block with ρ = 1.
fn forcing_slips(
    g: &Grid,
    kernel: DeltaKernel,
    pos: &[[f64; 2]],
    vel: &[[f64; 2]],
    ds: &[f64],
    (ux, uy): (&[f64], &[f64]),
    n_iter: usize,
) -> Vec<f64> {
    let mut m = MarkerSet::new();
    m.push_particle(3, [0.0; 2], pos, vel, ds).unwrap();
    let rho = vec![1.0; g.nx * g.ny];
    let fields = WindowFields { ux, uy, rho: &rho };
    let mut ibm = MultiDirectForcing::new();
    ibm.begin(Slab::single(*g, 0), kernel, &m, fields).unwrap();
    let r = ibm
        .run(fields, n_iter, 0.0, |_, _| Ok::<(), IbmError>(()), |s| s)
        .unwrap();
    assert_eq!(r.iterations, n_iter);
    r.slip
}

/// Round-off bound of the slip comparisons: both sides sum ≤ 16 products per
/// interpolation and ≤ 16·(markers) per pass, of values ≤ 0.1, in a different order; 1e-15
/// (≈ 70 ulp of the slips ~0.03) covers that, while halving the marker force shifts the
/// slip after one pass by g_b S_b / 2 ≥ 1e-3 here.
const SLIP_ROUND_OFF: f64 = 1e-15;

/// Markers (arbitrary sub-cell offsets, unequal arc lengths) at least 8 cells apart: no two
/// stencils overlap for any kernel (support ≤ 4).
fn isolated_markers() -> (Vec<[f64; 2]>, Vec<[f64; 2]>, Vec<f64>) {
    let pos = vec![
        [5.5, 6.5],
        [14.13, 7.71],
        [23.92, 5.05],
        [33.37, 14.5],
        [6.61, 22.28],
        [17.0, 31.0],
        [41.77, 33.19],
        [28.44, 27.63],
    ];
    let vel = (0..pos.len())
        .map(|k| [0.01 * k as f64 - 0.02, 0.005 * (k as f64).sin()])
        .collect();
    let ds = vec![1.0, 0.7, 1.3, 0.45, 0.9, 1.0, 1.15, 0.6];
    (pos, vel, ds)
}

#[test]
fn direct_forcing_slip_of_isolated_markers_shrinks_by_one_minus_s_times_sum_of_squared_weights() {
    let g = periodic(48, 40);
    let (ux, uy) = wavy_field(&g);
    let (pos, vel, ds) = isolated_markers();
    for kernel in DeltaKernel::ALL {
        for b in 0..pos.len() {
            // Closed form for one marker: S^k = (1 − s_b Σ_x D_b(x)²)^k S⁰.
            let st = reference_stencil(&g, kernel, pos[b]);
            let sum_d2: f64 = st.iter().map(|&(_, w)| w * w).sum();
            let factor = 1.0 - ds[b] * sum_d2;
            let (mut a, mut c) = (0.0, 0.0);
            for &(cell, w) in &st {
                a += ux[cell] * w;
                c += uy[cell] * w;
            }
            let s0 = (vel[b][0] - a).hypot(vel[b][1] - c);
            for n_iter in [1, 2, 5] {
                let got = forcing_slips(
                    &g,
                    kernel,
                    &pos[b..=b],
                    &vel[b..=b],
                    &ds[b..=b],
                    (&ux, &uy),
                    n_iter,
                );
                for (k, s) in got.iter().enumerate() {
                    let want = factor.powi(k as i32).abs() * s0;
                    assert!(
                        (s - want).abs() <= SLIP_ROUND_OFF,
                        "{kernel:?} marker {b} (s_b = {}, Σ D² = {sum_d2}): slip after {k} \
                         of {n_iter} passes {s:e}, closed form {want:e}",
                        ds[b]
                    );
                }
            }
        }
        // All markers at once: the max over markers follows the same per-marker factors.
        for n_iter in [1, 3] {
            let got = forcing_slips(&g, kernel, &pos, &vel, &ds, (&ux, &uy), n_iter);
            let want = predicted_slips(&g, kernel, &pos, &vel, &ds, (&ux, &uy), n_iter);
            for (k, (s, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (s - w).abs() <= SLIP_ROUND_OFF,
                    "{kernel:?}, {} isolated markers, pass {k} of {n_iter}: {s:e} vs {w:e}",
                    pos.len()
                );
            }
        }
    }
}

#[test]
fn direct_forcing_slip_of_overlapping_markers_follows_one_minus_the_overlap_matrix() {
    // A cluster whose stencils overlap (markers 0.6–1.5 cells apart, as on a particle
    // surface): the slip follows S ↦ (I − M) S with the off-diagonal overlaps included.
    let g = periodic(32, 30);
    let (ux, uy) = wavy_field(&g);
    let pos = vec![
        [10.2, 11.3],
        [11.0, 11.9],
        [11.7, 12.8],
        [12.1, 14.0],
        [13.6, 14.2],
        [9.3, 12.4],
    ];
    let vel: Vec<[f64; 2]> = (0..pos.len())
        .map(|k| [0.02 - 0.004 * k as f64, 0.003 * k as f64])
        .collect();
    let ds = vec![0.8, 0.9, 1.1, 0.7, 1.0, 0.5];
    for kernel in DeltaKernel::ALL {
        for n_iter in [1, 2, 4] {
            let got = forcing_slips(&g, kernel, &pos, &vel, &ds, (&ux, &uy), n_iter);
            let want = predicted_slips(&g, kernel, &pos, &vel, &ds, (&ux, &uy), n_iter);
            assert_eq!(got.len(), n_iter + 1);
            for (k, (s, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (s - w).abs() <= SLIP_ROUND_OFF,
                    "{kernel:?} cluster, pass {k} of {n_iter}: {s:e} vs (I − M)^k S⁰ {w:e}"
                );
            }
            // The overlap matters: the diagonal factor alone predicts a different slip.
            if n_iter == 1 {
                let alone: f64 = (0..pos.len())
                    .map(|b| {
                        forcing_slips(
                            &g,
                            kernel,
                            &pos[b..=b],
                            &vel[b..=b],
                            &ds[b..=b],
                            (&ux, &uy),
                            1,
                        )[1]
                    })
                    .fold(0.0, f64::max);
                assert!(
                    (alone - got[1]).abs() > 1e3 * SLIP_ROUND_OFF,
                    "{kernel:?}: the cluster does not test the overlap ({alone:e} vs {:e})",
                    got[1]
                );
            }
        }
    }
}

/// Two 38-marker circles of radius 6 a gap of 1 h apart in a uniform stream (their
/// stencils overlap in the gap), on one periodic block, the markers and the fields.
fn touching_pair() -> (Grid, MarkerSet, Vec<f64>, Vec<f64>, Vec<f64>) {
    let g = periodic(64, 40);
    let mut m = MarkerSet::new();
    for (id, c) in [(1u64, [19.3, 19.8]), (2, [32.3, 20.1])] {
        let pos = circle(c, 6.0, 38);
        let ds = closed_curve_arc_lengths(&pos);
        m.push_rigid_particle(id, c, [0.0; 2], 0.0, &pos, &ds)
            .unwrap();
    }
    let n = g.nx * g.ny;
    // ρ not uniform: A_bb' = Σ D D / ρ(x) is then not the plain overlap matrix.
    let rho: Vec<f64> = (0..n)
        .map(|c| 1.0 + 0.02 * ((c % 7) as f64 / 7.0))
        .collect();
    (g, m, vec![0.05; n], vec![0.01; n], rho)
}

/// [`touching_pair`] forced with the gain limit of the coupling on: `run` with a tolerance
/// (multi-direct passes to a residual, `ibm.slip_tolerance`), or the implicit solve
/// (`ibm.solver = "implicit"`). Returns the report and the slip measured afresh from the
/// force field (u* + f/(2ρ) interpolated by a new plan), the largest over the markers.
fn touching_pair_forced(
    n_iter: usize,
    tol: f64,
    implicit: bool,
) -> (polylbm::ibm::ForcingReport, f64) {
    let (g, m, ux, uy, rho) = touching_pair();
    let fields = WindowFields {
        ux: &ux,
        uy: &uy,
        rho: &rho,
    };
    let slab = Slab::single(g, 0);
    let mut ibm = MultiDirectForcing::new();
    ibm.set_gain_limit(true);
    ibm.begin(slab, DeltaKernel::TwoPoint, &m, fields).unwrap();
    let report = if implicit {
        ibm.run_implicit(
            fields,
            n_iter,
            tol,
            |_, _| Ok::<(), IbmError>(()),
            |s| s,
            |(_, v): polylbm::ibm::MarkerValues<'_>| {
                v.iter().fold([0.0; 2], |s, x| [s[0] + x[0], s[1] + x[1]])
            },
        )
        .unwrap()
    } else {
        ibm.run(fields, n_iter, tol, |_, _| Ok::<(), IbmError>(()), |s| s)
            .unwrap()
    };
    let (fx, fy) = ibm.force_field();
    let vx: Vec<f64> = (0..fx.len())
        .map(|c| ux[c] + fx[c] / (2.0 * rho[c]))
        .collect();
    let vy: Vec<f64> = (0..fy.len())
        .map(|c| uy[c] + fy[c] / (2.0 * rho[c]))
        .collect();
    let plan = StencilPlan::new(slab, DeltaKernel::TwoPoint, &m).unwrap();
    let mut at = vec![[0.0; 2]; plan.len()];
    plan.interpolate(&vx, &vy, &mut at).unwrap();
    let slip = at.iter().fold(0.0f64, |s, u| s.max(u[0].hypot(u[1])));
    (report, slip)
}

/// The regression of issue #22: three fixed passes leave the slip of a touching pair at
/// several per cent of the stream; both iterated forcings hold it below the tolerance, as
/// measured afresh from the force field they leave (not from their own residuals).
#[test]
fn slip_tolerance_holds_no_slip_of_a_touching_pair_where_three_passes_do_not() {
    // 1e-3 of the stream speed 0.051 (lattice units).
    let tol = 1e-3 * 0.05f64.hypot(0.01);
    let (fixed, fixed_slip) = touching_pair_forced(3, 0.0, false);
    assert!(
        fixed_slip > 10.0 * tol,
        "three passes hold the slip: {fixed:?}"
    );
    assert!(
        (fixed.slip[3] - fixed_slip).abs() < 1e-12,
        "{fixed:?} vs {fixed_slip}"
    );
    let (mdf, mdf_slip) = touching_pair_forced(2000, tol, false);
    assert!(mdf.iterations < 2000, "cap reached: {:?}", mdf.slip.last());
    assert!(
        mdf_slip < tol,
        "multi-direct: measured slip {mdf_slip} ≥ {tol}"
    );
    // The gain limit: the slip falls at every pass, also where stencils overlap.
    for w in mdf.slip.windows(2) {
        assert!(w[1] < w[0], "not monotone: {:?}", mdf.slip);
    }
    let (cg, cg_slip) = touching_pair_forced(200, tol, true);
    assert!(cg.iterations < 200, "cap reached: {:?}", cg.slip.last());
    // The CG residual is recursive; the slip of the force field it leaves agrees with it
    // to round-off.
    assert!(
        cg_slip < tol * (1.0 + 1e-6),
        "implicit: measured slip {cg_slip} ≥ {tol}"
    );
    assert!(
        cg.iterations < mdf.iterations,
        "CG took {} products, multi-direct {} passes",
        cg.iterations,
        mdf.iterations
    );
    eprintln!(
        "touching pair, slip ≤ {tol:.2e}: multi-direct {} passes, CG {} products; 3 passes leave {fixed_slip:.2e}",
        mdf.iterations, cg.iterations
    );
}
