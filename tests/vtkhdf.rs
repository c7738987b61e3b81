//! The VTKHDF outputs (issue #23, item 1) opened by VTK's own `vtkHDFReader` (the `vtk`
//! package from PyPI in scripts/test's virtual environment; `tests/vtkhdf_read.py`):
//! `fields_<step>.h5` is an ImageData of the lattice whose cell data are the file's own
//! datasets (ρ and u the same bits h5py reads), with pressure, vorticity and the solid
//! fraction; `particles_<step>.vtkhdf` holds the outlines as PolyData with the particles'
//! data. The derived fields are the same bits on 1, 2 and 3 ranks.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Run TWO_PARTICLES (two particles settling, 250 steps, snapshots at 0, 125, 250) on
/// `ranks` ranks in a scratch directory named after `tag`; returns the output directory.
fn run(tag: &str, ranks: usize) -> PathBuf {
    mpirun_case_text(&format!("vtkhdf-{tag}-{ranks}"), TWO_PARTICLES, ranks)
}

/// What `vtkHDFReader` reads of the steps' files, or `None` (recorded as a skip) when the
/// Python environment has no `vtk`.
fn vtk_read(out: &Path, steps: &[u64]) -> Option<serde_json::Value> {
    if !python_imports(
        "vtkhdf_outputs_are_read_by_vtks_own_reader",
        "vtkmodules.vtkIOHDF",
    ) {
        return None;
    }
    let py = python();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/vtkhdf_read.py");
    let mut c = Command::new(&py);
    c.arg(script).arg(out);
    for s in steps {
        c.arg(s.to_string());
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "vtkhdf_read.py failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    Some(serde_json::from_slice(&o.stdout).unwrap())
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The polygons stored in the field file (ids, offsets, flat vertices).
fn polygons(out: &Path, step: u64) -> (Vec<u64>, Vec<u64>, Vec<f64>) {
    let path = out.join(polylbm::io::field_file_name(step));
    let mut r = polylbm::io::H5Reader::open_serial(&path).unwrap();
    (
        r.read_all_u64("particles/ids").unwrap(),
        r.read_all_u64("particles/offsets").unwrap(),
        r.read_all_f64("particles/vertices").unwrap(),
    )
}

/// Broke: ParaView users had to pick the legacy XDMF reader (the Xdmf3 ones skip `u`), and
/// the files held no pressure, vorticity or solid fraction. VTK's reader now opens both
/// files of two snapshots of a 2-rank run, and every value it reads is the run's own: ρ and
/// u as `fields_<step>.h5` holds them (bits), the particles' outlines as the field file's
/// polygons and their velocity, ω and load as `particles.csv` (bits), and the solid
/// fraction sums to the particles' area (exact cell areas: Σ φ h² = Σ A_p to 1e-12, the
/// particles being apart and inside the domain).
#[test]
fn vtkhdf_outputs_are_read_by_vtks_own_reader() {
    let out = run("read", 2);
    let steps = [0u64, 250];
    let Some(v) = vtk_read(&out, &steps) else {
        return;
    };
    let rows = particle_csv_rows(&out);
    let h = 2.0e-4;
    for step in steps {
        let s = &v[step.to_string()];
        let img = &s["image"];
        let f = read_fields(&out, step);
        assert_eq!(img["class"], "vtkImageData");
        assert_eq!(
            img["dimensions"],
            serde_json::json!([f.nx + 1, f.ny + 1, 1])
        );
        assert_eq!(f64s(&img["spacing"])[..2], [h, h]);
        assert_eq!(f64s(&img["origin"]), [0.0, 0.0, 0.0]);
        let a = &img["arrays"];
        assert_eq!(bits(&f64s(&a["rho"])), bits(&f.rho), "step {step}: rho");
        assert_eq!(bits(&f64s(&a["u"])), bits(&f.u), "step {step}: u");
        // p − p₀ = c_s² (ρ − ρ_f): lattice speed h/Δt = 0.5 m/s for τ = 0.8, ν = 1e-5.
        let c = h / ((0.8 - 0.5) * h * h / 3e-5);
        for (p, r) in f64s(&a["pressure"]).iter().zip(&f.rho) {
            assert!((p - (r - 1000.0) * c * c / 3.0).abs() <= 1e-9 * (1.0 + p.abs()));
        }
        assert_eq!(f64s(&a["vorticity"]).len(), f.nx * f.ny);
        let (ids, offsets, verts) = polygons(&out, step);
        let area: f64 = (0..ids.len())
            .map(|k| {
                let vs = &verts[2 * offsets[k] as usize..2 * offsets[k + 1] as usize];
                let n = vs.len() / 2;
                0.5 * (0..n)
                    .map(|i| {
                        let j = (i + 1) % n;
                        vs[2 * i] * vs[2 * j + 1] - vs[2 * j] * vs[2 * i + 1]
                    })
                    .sum::<f64>()
                    .abs()
            })
            .sum();
        let covered: f64 = f64s(&a["solid_fraction"]).iter().sum::<f64>() * h * h;
        assert!(
            (covered - area).abs() < 1e-12 * area,
            "step {step}: solid fraction covers {covered:e} m², the particles {area:e} m²"
        );
        let p = &s["particles"];
        assert_eq!(p["class"], "vtkPolyData");
        assert_eq!(p["cells"], 2);
        let pts = f64s(&p["points"]);
        let xy: Vec<f64> = pts.chunks(3).flat_map(|q| [q[0], q[1]]).collect();
        assert_eq!(bits(&xy), bits(&verts), "step {step}: outlines");
        let offs: Vec<u64> = f64s(&p["offsets"]).iter().map(|&o| o as u64).collect();
        assert_eq!(offs, offsets);
        let pa = &p["arrays"];
        assert_eq!(f64s(&pa["id"]), [1.0, 2.0]);
        let here: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] == step as f64).collect();
        assert_eq!(here.len(), 2);
        let vel = f64s(&pa["velocity"]);
        let omega = f64s(&pa["omega"]);
        let force = f64s(&pa["force"]);
        let torque = f64s(&pa["torque"]);
        for (k, r) in here.iter().enumerate() {
            // particles.csv: step,time,id,x,y,theta,vx,vy,omega,fx,fy,torque
            assert_eq!(bits(&vel[3 * k..3 * k + 3]), bits(&[r[6], r[7], 0.0]));
            assert_eq!(omega[k].to_bits(), r[8].to_bits());
            assert_eq!(bits(&force[3 * k..3 * k + 3]), bits(&[r[9], r[10], 0.0]));
            assert_eq!(torque[k].to_bits(), r[11].to_bits());
        }
    }
    // The flow has started by the last snapshot: the derived fields are not trivial.
    let last = &v["250"]["image"]["arrays"];
    let w = f64s(&last["vorticity"]);
    assert!(w.iter().any(|x| x.abs() > 1.0), "vorticity stays ≈ 0");
}

/// The derived fields (pressure, vorticity across the slab boundaries, solid fraction) are
/// the same bits on 1, 2 and 3 ranks, and the case is recorded in the file (its text and τ).
#[test]
fn derived_fields_are_the_same_bits_on_1_2_and_3_ranks() {
    // Step 0 too: before the first step a rank holds no ghosts (broke: the solid fraction
    // of the rows next to a neighbour's particle was missing at step 0 on 2 ranks).
    let read = |out: &Path| {
        let mut v: Vec<Vec<f64>> = Vec::new();
        for step in [0, 250] {
            let path = out.join(polylbm::io::field_file_name(step));
            let mut r = polylbm::io::H5Reader::open_serial(&path).unwrap();
            for n in ["pressure", "vorticity", "solid_fraction"] {
                v.push(r.read_all_f64(n).unwrap());
            }
        }
        let path = out.join(polylbm::io::field_file_name(250));
        let r = polylbm::io::H5Reader::open_serial(&path).unwrap();
        let case = r.attr_str("/", "case").unwrap();
        let tau = r.attr_f64("/", "tau").unwrap();
        (v, case, tau)
    };
    let (one, case, tau) = read(&run("ranks", 1));
    assert!(case.contains("star") && case.contains("[dem]"), "{case}");
    assert_eq!(tau, 0.8);
    for ranks in [2, 3] {
        let (v, _, _) = read(&run("ranks", ranks));
        for (k, name) in ["pressure", "vorticity", "solid_fraction"]
            .iter()
            .cycle()
            .take(6)
            .enumerate()
        {
            assert_eq!(bits(&v[k]), bits(&one[k]), "{name} ({k}) on {ranks} ranks");
        }
    }
}
