//! Shortened versions of the paper's benchmark cases that still assert the physics
//! (the full runs are cases with `scripts/check_case.py`; see the README).

mod common;
use common::*;

fn run_case(tag: &str, file: &str, sets: &[&str]) -> std::path::PathBuf {
    let dir = scratch(tag);
    let c = case(file);
    let mut args = vec!["run", c.to_str().unwrap(), "--out", dir.to_str().unwrap()];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    assert_ok(&polylbm(&args, 2));
    dir
}

/// (time, id, y, fx, fy) rows of particles.csv.
fn rows(dir: &std::path::Path) -> Vec<(f64, u64, f64, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("particles.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |i: usize| v[i].parse::<f64>().unwrap();
            (f(1), v[2].parse().unwrap(), f(4), f(9), f(10))
        })
        .collect()
}

#[test]
fn fixed_cylinder_drag_is_within_1_5_percent_of_schafer_turek_at_d_over_h_20() {
    // Schäfer & Turek (1996) 2D-1, Re = 20: c_D = 5.5795 (featflow reference value).
    // With the markers on the surface the IBM's diffuse interface adds ≈ 3.7 % at D/h = 20
    // (first order in h). The case retracts them 0.3 h into the cylinder (`ibm.retraction`,
    // Breugem 2012, J. Comput. Phys. 231, 4469), which leaves −0.22 % at 40 s; this shortened
    // run (20 s, mean over t ∈ [15, 20] s, where pressure waves of the start still ring at the
    // 1 % level) measured −0.48 %. 1.5 % keeps a margin for that ringing and still fails
    // without the retraction (+3.4 % over the same window). c_D = 2 F_x/(ρ U_mean² D),
    // U_mean = 0.2 m/s, D = 0.1 m.
    let dir = run_case(
        "st20",
        "cylinder_schafer_turek.toml",
        &[
            "domain.h=0.005",
            "fluid.tau=0.65",
            "time.end=20",
            "output.interval=0",
            "output.particle_interval=0.05",
            "checkpoint.interval=0",
        ],
    );
    let late: Vec<f64> = rows(&dir)
        .into_iter()
        .filter(|r| r.0 >= 15.0)
        .map(|r| 2.0 * r.3 / (1.0 * 0.2 * 0.2 * 0.1))
        .collect();
    assert!(late.len() > 50);
    let cd = late.iter().sum::<f64>() / late.len() as f64;
    let err = (cd / 5.5795 - 1.0).abs();
    assert!(
        err < 0.015,
        "c_D = {cd:.4} ({:.2} % off 5.5795)",
        100.0 * err
    );
}

#[test]
fn sixteen_gon_falls_like_the_disk() {
    // The paper (§3.1, Fig. 5) finds the 16-gon's vertical position nearly equal to the
    // disk's. Shortened and coarsened (h = 2e-4 m, d/h = 12.5, 0.3 s of the fall): the
    // 16-gon's drop stays within 2 % of the disk's drop at every sample.
    let sets = [
        "domain.h=2e-4",
        "time.end=0.3",
        "output.interval=0",
        "checkpoint.interval=0",
        "output.particle_interval=0.01",
    ];
    let disk = rows(&run_case("sed-disk", "sedimentation_disk.toml", &sets));
    let poly = rows(&run_case("sed-16", "sedimentation_polygon16.toml", &sets));
    assert_eq!(disk.len(), poly.len());
    let y0 = disk[0].2;
    let mut checked = 0;
    for (d, p) in disk.iter().zip(&poly).skip(5) {
        let (dd, dp) = (y0 - d.2, y0 - p.2);
        assert!(
            dd > 0.0 && (dp / dd - 1.0).abs() < 0.02,
            "t = {}: drop {dd:e} vs {dp:e}",
            d.0
        );
        checked += 1;
    }
    assert!(checked > 20);
    // And it does fall with a hydrodynamic force opposing gravity (not a free fall).
    let last = disk.last().unwrap();
    assert!(last.4 > 0.0);
}
