//! IBM variants under `mpirun`: multi-direct forcing (`ibm.iterations > 1`) and the Peskin
//! 4-point kernel (`ibm.kernel = "peskin4"`, support 4: three halo rows) give byte-identical
//! `particles.csv` and bit-identical fields on 1, 2 and 3 ranks, and the Peskin kernel's
//! settling disk feels the drag of the Roma kernel's.

mod common;
use common::*;

fn case_file(tag: &str, text: &str) -> std::path::PathBuf {
    let d = scratch(tag);
    let p = d.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn assert_same(a: &(String, Snapshot), b: &(String, Snapshot), what: &str) {
    assert!(a.0 == b.0, "particles.csv differs: {what}");
    assert!(bits(&a.1.u) == bits(&b.1.u), "u differs: {what}");
    assert!(bits(&a.1.rho) == bits(&b.1.rho), "rho differs: {what}");
}

/// The last row of each particle in `csv` (id order as written).
fn last_rows(csv: &str, n: usize) -> Vec<Vec<f64>> {
    let mut v: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    v.split_off(v.len() - n)
}

/// [`TWO_PARTICLES`] (a 16-gon and a star that touch and slide, crossing slab faces on 2
/// and 3 ranks) with three direct-forcing iterations. The iterations must change the run
/// (else the multi-forcing path did not run), and the result must not depend on the ranks.
#[test]
fn multi_direct_forcing_is_bit_identical_on_1_2_3_ranks() {
    let case = case_file("mdf", TWO_PARTICLES);
    let sets = ["ibm.iterations=3", "time.end=0.05"];
    let (one, _) = run_particle_case("mdf", &case, &sets, 1);
    let (single, _) = run_particle_case("mdf-it1", &case, &["time.end=0.05"], 1);
    assert!(
        one.0 != single.0,
        "ibm.iterations = 3 gave the same particles.csv as 1: the iterations did not run"
    );
    for ranks in [2, 3] {
        let (r, _) = run_particle_case("mdf", &case, &sets, ranks);
        assert_same(
            &one,
            &r,
            &format!("ibm.iterations = 3 on {ranks} ranks vs 1"),
        );
    }
}

/// One 16-gon disk (radius 1 mm = 5 h, ρ_p/ρ_f = 2) settling from rest in a 30 × 60 box
/// of walls, h = 2e-4 m, ν = 1e-5 m²/s, τ = 0.8 (Δt = 4e-4 s), to t = 0.06 s (150 steps).
const SETTLING: &str = r#"
name = "settle"
[domain]
lx = 0.006
ly = 0.012
h = 2.0e-4
[fluid]
rho = 1000.0
nu = 1.0e-5
tau = 0.8
[boundary]
left = { type = "wall" }
right = { type = "wall" }
bottom = { type = "wall" }
top = { type = "wall" }
[time]
end = 0.06
[output]
interval = 0.0
particle_interval = 0.002
[checkpoint]
at_end = false
[ibm]
kernel = "peskin4"
[dem]
contact_law = "hertz"
kn = 1.0e7
kt = 1.0e6
friction = 0.3
restitution = 0.5
gravity = [0.0, -9.81]
[[particles]]
id = 1
shape = { kind = "disk", radius = 0.001, sides = 16 }
position = [0.0031, 0.008]
density = 2000.0
"#;

/// The Peskin 4-point kernel end to end: bit-identical on 1 and 3 ranks (20-row slabs, the
/// 4-cell stencils and the 3 halo rows cross the faces), and the physics of a settling disk:
/// it falls (v_y < 0) against an upward hydrodynamic force (f_y > 0), and its fall speed and
/// drag agree with the Roma 3-point run within 10 %. Both kernels satisfy the same moment
/// conditions (src/ibm/kernel.rs) and differ in the width of the diffuse interface, i.e. in
/// the effective radius of the body: a shift of a few tenths of h (Breugem, J. Comput.
/// Phys. 231 (2012) 4469, §3, for Roma-type kernels) on a radius of 5 h changes the drag
/// of a confined disk by a few per cent; 10 % is that bound with a margin, while a kernel
/// spreading the wrong amount of force (a lost normalisation, a wrong sign) would change
/// the drag by its own factor.
#[test]
fn peskin4_kernel_runs_bit_identically_on_1_and_3_ranks_and_drags_like_roma3() {
    let case = case_file("peskin4", SETTLING);
    let (p1, _) = run_particle_case("peskin4", &case, &[], 1);
    let (p3, _) = run_particle_case("peskin4", &case, &[], 3);
    assert_same(&p1, &p3, "peskin4 on 3 ranks vs 1");
    let (roma, _) = run_particle_case("roma3", &case, &["ibm.kernel=\"roma3\""], 1);
    assert!(roma.0 != p1.0, "the kernel setting had no effect");
    let (p, r) = (&last_rows(&p1.0, 1)[0], &last_rows(&roma.0, 1)[0]);
    assert!((p[1] - 0.06).abs() < 1e-9, "ended at {}", p[1]);
    for (k, row) in [("peskin4", p), ("roma3", r)] {
        assert!(row[7] < -1e-3, "{k}: the disk does not fall: {row:?}");
        assert!(row[10] > 0.0, "{k}: no upward drag: {row:?}");
    }
    let dv = p[7] / r[7] - 1.0;
    let df = p[10] / r[10] - 1.0;
    assert!(
        dv.abs() < 0.1 && df.abs() < 0.1,
        "peskin4 vs roma3: v_y {:e} vs {:e} ({:+.1} %), f_y {:e} vs {:e} ({:+.1} %)",
        p[7],
        r[7],
        100.0 * dv,
        p[10],
        r[10],
        100.0 * df
    );
}

/// The Schäfer–Turek 2D-2 case at D/h = 10 (h = 1 cm, 220 × 41 cells, τ = 0.52: lattice
/// U_max 0.1; a 32-gon, markers 0.98 h apart), 150 steps from an impulsive start: on
/// 3 ranks the cylinder (10 rows) crosses both slab faces. Multi-direct passes take 350 per
/// step on average to reach the tolerance, conjugate gradients 10.
fn cylinder_2d2_coarse() -> (std::path::PathBuf, Vec<&'static str>) {
    let case = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join("cylinder_schafer_turek_2d2.toml");
    let sets = vec![
        "domain.h=1e-2",
        "fluid.tau=0.52",
        "particles[0].shape.sides=32",
        "time.end=0.1",
        // An impulsive start: the slip is large from the first step.
        "boundary.left.ramp=0",
        "output.particle_interval=6.666666666666667e-3",
    ];
    (case, sets)
}

/// The iterated forcings of `ibm.slip_tolerance` on a fixed cylinder whose stencils cross
/// slab faces: multi-direct passes to a residual and the implicit solve (conjugate
/// gradients with dot products over all markers) each give the same bits on 1 rank,
/// 2 ranks × 2 threads and 3 ranks; they must change the run against the case's three
/// fixed passes, and the summary must report every step converged (none at the cap) to
/// below the tolerance, with more passes than three.
#[test]
fn iterated_and_implicit_forcing_are_bit_identical_on_1_2_3_ranks() {
    let (case, base) = cylinder_2d2_coarse();
    let (fixed, _) = run_particle_case("ibm-tol-fixed", &case, &base, 1);
    for (tag, solver) in [("ibm-tol-mdf", "multi_direct"), ("ibm-tol-cg", "implicit")] {
        let solver_set = format!("ibm.solver=\"{solver}\"");
        let mut sets = base.clone();
        // 1e-4 m/s: 1e-4 of U_mean (lattice 6.7e-6).
        sets.extend(["ibm.iterations=2000", "ibm.slip_tolerance=1e-4"]);
        sets.push(solver_set.as_str());
        let (one, summary) = run_particle_case(tag, &case, &sets, 1);
        assert!(
            one.0 != fixed.0,
            "{solver}: the same particles.csv as 3 fixed passes"
        );
        let f = summary.ibm_forcing.expect("summary.json: ibm_forcing");
        assert_eq!(f.capped_steps, 0, "{solver}: {f:?}");
        assert!(f.max_final_slip < 1e-4, "{solver}: {f:?}");
        assert!(f.mean_passes > 3.0, "{solver}: {f:?}");
        let (t2, _) = run_particle_case_threads(tag, &case, &sets, 2, 2);
        assert_same(&one, &t2, &format!("{solver} on 2 ranks × 2 threads vs 1"));
        let (r3, _) = run_particle_case(tag, &case, &sets, 3);
        assert_same(&one, &r3, &format!("{solver} on 3 ranks vs 1"));
    }
}
