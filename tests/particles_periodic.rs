//! Particles with a periodic bottom/top (issue #5): real `mpirun` runs of a narrow, tall
//! box (walls left and right, periodic in y) in which a falling disk leaves through the
//! bottom face and re-enters at the top. The periodic face is also the face between the
//! last rank and rank 0, so the disk migrates from rank 0 to the last rank with its
//! history, and while it straddles the face it is a ghost on the other side, its
//! markers' stencils and inside-fluid cells wrap into the top rows. `particles.csv` is
//! byte-identical and the fields are bit-identical on 1, 2 and 3 ranks.

mod common;
use common::*;

/// Run the case on `ranks` ranks with overrides; (particles.csv, last fields).
fn run(tag: &str, sets: &[&str], ranks: usize) -> (String, Snapshot) {
    run_text(tag, PERIODIC_FALL, sets, ranks)
}

/// As [`run`] for the case `text`, without checkpoints.
fn run_text(tag: &str, text: &str, sets: &[&str], ranks: usize) -> (String, Snapshot) {
    let case = scratch(&format!("{tag}-{ranks}r-case")).join("case.toml");
    std::fs::write(&case, text).unwrap();
    let mut all = vec!["checkpoint.interval=0", "checkpoint.at_end=false"];
    all.extend_from_slice(sets);
    run_particle_case(tag, &case, &all, ranks).0
}

/// (id, y) of every row of particles.csv.
fn ys(csv: &str, id: f64) -> Vec<f64> {
    csv.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap())
                .collect::<Vec<f64>>()
        })
        .filter(|v| v[2] == id)
        .map(|v| v[4])
        .collect()
}

#[test]
fn particle_crossing_the_periodic_face_is_bit_identical_on_1_2_3_ranks() {
    let ly = 0.006;
    // The even split, fixed: rank 0 holds y < ly/ranks, the last rank y ≥ ly (ranks−1)/ranks.
    let fixed = ["balance.every=0"];
    let one = run("pfall", &fixed, 1);
    let y1 = ys(&one.0, 1.0);
    assert!(y1.len() > 30, "samples of particle 1");
    assert!(
        y1.iter().all(|y| (0.0..ly).contains(y)),
        "centroids stay in [0, L_y)"
    );
    // The crossing: from just above y = 0 to just below y = L_y between two samples.
    let k = y1
        .windows(2)
        .position(|w| w[0] < 0.5e-3 && w[1] > ly - 0.5e-3)
        .expect("particle 1 crosses the bottom face and re-enters at the top");
    assert!(k > 0 && k + 2 < y1.len(), "the crossing is inside the run");
    // It kept falling after re-entering (the run goes on for a few samples).
    assert!(
        y1.last().unwrap() < &y1[k + 1],
        "still falling after the crossing"
    );
    let y2 = ys(&one.0, 2.0);
    assert!(y2.last().unwrap() < &y2[0], "particle 2 falls too");
    for ranks in [2, 3] {
        // Owner before the crossing is rank 0, after it the last rank (even split).
        let slab = |y: f64| ((y / ly) * ranks as f64).floor() as usize;
        assert_eq!(slab(y1[k]), 0);
        assert_eq!(slab(y1[k + 1]), ranks - 1);
        let other = run("pfall", &fixed, ranks);
        assert!(one.0 == other.0, "particles.csv differs on {ranks} ranks");
        assert!(
            bits(&one.1.u) == bits(&other.1.u),
            "u differs on {ranks} ranks"
        );
        assert!(
            bits(&one.1.rho) == bits(&other.1.rho),
            "rho differs on {ranks} ranks"
        );
    }
    // With the rows re-split by cost every 50 steps too (the cost boxes wrap).
    let other = run("pfall-bal", &["balance.every=50"], 3);
    assert!(
        one.0 == other.0,
        "particles.csv differs on 3 re-split ranks"
    );
    assert!(
        bits(&one.1.u) == bits(&other.1.u),
        "u differs on 3 re-split ranks"
    );
}

#[test]
fn fully_periodic_box_with_a_particle_across_both_faces_is_bit_identical() {
    // Periodic on all four sides; the disk starts across the left/right face (centre
    // 0.3 mm from x = 0, radius 0.5 mm) and falls through the bottom face: its contacts,
    // stencils and inside-fluid cells wrap in x and y.
    let text = PERIODIC_FALL
        .replace(
            "left = { type = \"wall\" }",
            "left = { type = \"periodic\" }",
        )
        .replace(
            "right = { type = \"wall\" }",
            "right = { type = \"periodic\" }",
        )
        .replace("position = [0.0012, 0.0008]", "position = [0.0003, 0.0008]")
        .replace("end = 0.04", "end = 0.025")
        .replace("interval = 0.04", "interval = 0.025");
    assert!(text.contains("left = { type = \"periodic\" }") && text.contains("0.0003, 0.0008"));
    let sets = ["balance.every=0"];
    let one = run_text("pxy", &text, &sets, 1);
    let y1 = ys(&one.0, 1.0);
    assert!(
        y1.windows(2)
            .any(|w| w[0] < 0.5e-3 && w[1] > 0.006 - 0.5e-3),
        "particle 1 crosses the bottom face"
    );
    let other = run_text("pxy", &text, &sets, 3);
    assert!(one.0 == other.0, "particles.csv differs on 3 ranks");
    assert!(bits(&one.1.u) == bits(&other.1.u), "u differs on 3 ranks");
    assert!(
        bits(&one.1.rho) == bits(&other.1.rho),
        "rho differs on 3 ranks"
    );
}
