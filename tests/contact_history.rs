//! Particle state through checkpoints, proven on the state itself: the particle state of a
//! checkpoint (the typed `particle_state/` group, read into
//! `polylbm::coupling::particles::CouplingState`) is read back here and shows the configuration the test claims.
//!
//! * A run of periodic particles restarted while a particle straddles the periodic face
//!   ends bit for bit like the uninterrupted run.
//! * A run restarted while two particles touch with a non-zero tangential spring ends bit
//!   for bit like the uninterrupted run.
//! * A touching pair keeps its contact, with its history, while one of its particles
//!   migrates to another rank: the 2-rank run equals the 1-rank run bit for bit, step by
//!   step.

mod common;
use common::*;

use polylbm::coupling::particles::CouplingState;
use std::path::{Path, PathBuf};

/// The particle state stored in a checkpoint file (the typed datasets of format 3,
/// read as a restart reads them).
fn checkpoint_state(path: &Path) -> CouplingState {
    polylbm::coupling::checkpoint::typed::read_coupling_file(path).unwrap_or_else(|e| panic!("{e}"))
}

fn checkpoint(dir: &Path, step: u64) -> PathBuf {
    dir.join(polylbm::io::checkpoint::checkpoint_file_name(step))
}

fn run_ok(ranks: usize, case: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    assert_ok(&mpirun(ranks, 1, &args));
}

fn assert_same_run(a: &Path, b: &Path, what: &str) {
    let (ca, cb) = (
        std::fs::read_to_string(a.join("particles.csv")).unwrap(),
        std::fs::read_to_string(b.join("particles.csv")).unwrap(),
    );
    assert!(ca == cb, "particles.csv differs: {what}");
    let step = last_step(a);
    assert_eq!(step, last_step(b), "{what}");
    let (fa, fb) = (read_fields(a, step), read_fields(b, step));
    assert!(bits(&fa.u) == bits(&fb.u), "u differs: {what}");
    assert!(bits(&fa.rho) == bits(&fb.rho), "rho differs: {what}");
}

fn write_case(tag: &str, text: &str) -> (PathBuf, PathBuf) {
    let d = scratch(tag);
    let case = d.join("case.toml");
    std::fs::write(&case, text).unwrap();
    (d, case)
}

#[test]
fn restart_of_periodic_particles_straddling_the_face_matches_the_uninterrupted_run() {
    let (d, case) = write_case("ch-periodic", PERIODIC_FALL);
    let full = d.join("full");
    let part = d.join("part");
    run_ok(1, &case, &full, &[]);
    // Δt = 0.3 h²/(3ν) = 1e-4 s: 400 steps; stop at step 200 (t = 0.02 s).
    run_ok(2, &case, &part, &["--set", "time.end=0.02"]);
    let st = checkpoint_state(&checkpoint(&part, 200));
    let disk = st.dem.particles.iter().find(|p| p.id == 1).unwrap();
    // The disk straddles the periodic face at the checkpoint (its centroid within a
    // radius of y = 0 or y = ly; positions are kept wrapped into [0, ly)).
    let (r, ly) = (0.0005, 0.006);
    assert!(
        disk.pos.y < r || disk.pos.y > ly - r,
        "the disk does not straddle the periodic face at the checkpoint: y = {}",
        disk.pos.y
    );
    run_ok(3, &case, &part, &["--restart", "latest"]);
    assert_same_run(
        &full,
        &part,
        "periodic restart (2 → 3 ranks) vs uninterrupted",
    );
}

/// 30 × 60 cells of 0.2 mm (walls all round; ν = 2e-5 m²/s, Δt = 0.3 h²/(3ν) = 2e-4 s,
/// 400 steps): a light 16-gon (id 1, 1300 kg/m³) and a heavy one (id 2, 2500 kg/m³)
/// 0.1 mm to its right and 2.45 mm above it. The heavy one catches up by step ~80 and then
/// pushes the light one down and to the left through an oblique, frictional contact (the
/// gravity's x component breaks the symmetry), so the pair's tangential spring is non-zero
/// (≈ 3–5e-3 N/m, sticking) from then on; the light one's centroid crosses y = 6 mm, the
/// face between the two slabs of a 2-rank run (even split, balancing off), at step ~370
/// while the heavy one stays above it (y ≈ 8.2 mm). Max fluid speed ≈ 0.06 m/s, Mach 0.1.
const PRESSED_PAIR: &str = r#"
name = "pressed_pair"
[domain]
lx = 0.006
ly = 0.012
h = 2.0e-4
[fluid]
rho = 1000.0
nu = 2.0e-5
tau = 0.8
[time]
end = 0.08
[output]
interval = 0.04
particle_interval = 2.0e-4
[balance]
every = 0
[ibm]
kernel = "roma3"
[dem]
contact_law = "hertz"
kn = 1.0e7
kt = 1.0e6
friction = 0.3
restitution = 0.5
gravity = [0.2, -9.81]
[[particles]]
id = 1
shape = { kind = "disk", radius = 0.0012, sides = 16 }
position = [0.0030, 0.0080]
density = 1300.0
[[particles]]
id = 2
shape = { kind = "disk", radius = 0.0012, sides = 16 }
position = [0.0031, 0.01045]
density = 2500.0
"#;

/// Time step of [`PRESSED_PAIR`] (s) and its number of steps.
const DT_PAIR: f64 = 2e-4;
const STEPS_PAIR: u64 = 400;
/// The face between the slabs of a 2-rank run of [`PRESSED_PAIR`]: row 30 of 60, m.
const SLAB_FACE_Y: f64 = 30.0 * 2.0e-4;

/// The largest |tangential spring| (N/m) of the pair (1, 2) in a checkpoint's state, or
/// `None` if the pair is not in contact there.
fn pair_spring(st: &CouplingState) -> Option<f64> {
    let states = st.dem.pair_history.get((1, 2));
    (!states.is_empty()).then(|| states.iter().map(|s| s.spring.norm()).fold(0.0, f64::max))
}

#[test]
fn restart_while_a_frictional_contact_is_active_matches_the_uninterrupted_run() {
    let (d, case) = write_case("ch-pressed-restart", PRESSED_PAIR);
    let full = d.join("full");
    let part = d.join("part");
    run_ok(1, &case, &full, &[]);
    // Stop at step 200 (t = 0.04 s), mid-contact.
    run_ok(2, &case, &part, &["--set", "time.end=0.04"]);
    let st = checkpoint_state(&checkpoint(&part, 200));
    let spring = pair_spring(&st).expect("the pair is not in contact at the checkpoint");
    // A spring of the size the contact carries (≈ 4e-3 N/m at step 200), far from zero:
    // the restart must carry a live friction history, not a fresh contact.
    assert!(
        spring > 1e-4,
        "the pair's tangential spring at the checkpoint is {spring:e} N/m, not active"
    );
    run_ok(3, &case, &part, &["--restart", "latest"]);
    assert_same_run(
        &full,
        &part,
        "restart with an active frictional contact (2 → 3 ranks) vs uninterrupted",
    );
}

#[test]
fn contact_across_a_migration_keeps_its_history_bit_for_bit() {
    let (d, case) = write_case("ch-pressed-migrate", PRESSED_PAIR);
    let (one, two) = (d.join("one"), d.join("two"));
    run_ok(1, &case, &one, &[]);
    run_ok(2, &case, &two, &[]);
    assert_same_run(&one, &two, "pressed pair, 2 ranks vs 1 rank");
    // The step at which particle 1's centroid crosses the slab face (its owner changes
    // from rank 1 to rank 0) while particle 2 stays above it.
    let rows = particle_csv_rows(&two);
    let y_of = |step: u64, id: u64| {
        rows.iter()
            .find(|r| r[0] as u64 == step && r[2] as u64 == id)
            .map(|r| r[4])
            .unwrap_or_else(|| panic!("no particles.csv row for step {step}, id {id}"))
    };
    let cross = (1..=STEPS_PAIR)
        .find(|&s| y_of(s - 1, 1) >= SLAB_FACE_Y && y_of(s, 1) < SLAB_FACE_Y)
        .expect("particle 1 never crosses the slab face: no migration to test");
    assert!(
        y_of(cross + 3, 2) >= SLAB_FACE_Y,
        "particle 2 crossed too: the pair would not straddle the ranks"
    );
    assert!(
        cross + 3 <= STEPS_PAIR,
        "the crossing at step {cross} is too late"
    );
    // The same runs again to 3 steps past the crossing with a checkpoint every step, the
    // last 6 kept: each holds the pair history gathered from the particles' owners, so the
    // contact is seen at every step from 2 before the crossing to 3 after it (the owner
    // changes at the step after the crossing, when the particles are redistributed).
    let end = format!("time.end={:e}", (cross + 3) as f64 * DT_PAIR);
    let every_step = [
        "--set",
        &end,
        "--set",
        "checkpoint.interval=2e-4",
        "--set",
        "checkpoint.keep=6",
    ];
    let (one_ck, two_ck) = (d.join("one-ck"), d.join("two-ck"));
    run_ok(1, &case, &one_ck, &every_step);
    run_ok(2, &case, &two_ck, &every_step);
    for s in cross - 2..=cross + 3 {
        let (a, b) = (
            checkpoint_state(&checkpoint(&one_ck, s)),
            checkpoint_state(&checkpoint(&two_ck, s)),
        );
        let spring = pair_spring(&b)
            .unwrap_or_else(|| panic!("2 ranks: no contact of the pair at step {s}"));
        assert!(spring > 1e-4, "2 ranks, step {s}: spring {spring:e} N/m");
        assert!(
            a.dem.pair_history.get((1, 2)) == b.dem.pair_history.get((1, 2)),
            "step {s} (crossing at {cross}): the pair history differs between 1 and 2 ranks"
        );
    }
    eprintln!(
        "particle 1 crosses the slab face at step {cross} (t = {:.4} s)",
        cross as f64 * DT_PAIR
    );
}

/// The fixtures of checkpoint format 2 (the particle state as JSON packed in a `u64`
/// dataset), written by the binary of 1e7d545 (the last to write that format), which gives
/// the same bits as today's for these cases.
fn format2_fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/format2")
        .join(name)
}

/// Broke: the particle state was JSON text packed into `uint64`, which h5py cannot read
/// as arrays (issue #23, item 3). A checkpoint now holds `particle_state/` as typed
/// datasets: h5py reads the positions as (n, 2) float64 and the pair history's keys as
/// (k, 2) uint64, and they hold the run's values — the positions equal the particles.csv
/// rows of the checkpoint's step bit for bit, and the pressed pair's live contact is there.
#[test]
fn checkpoint_particle_state_is_typed_arrays_h5py_reads() {
    let (d, case) = write_case("ch-typed", PRESSED_PAIR);
    let part = d.join("part");
    run_ok(1, &case, &part, &["--set", "time.end=0.04"]);
    let ck = checkpoint(&part, 200);
    let mut r = polylbm::io::H5Reader::open_serial(&ck).unwrap();
    let g = polylbm::coupling::checkpoint::typed::GROUP;
    let ids = r.read_all_u64(&format!("{g}/id")).unwrap();
    assert_eq!(ids, vec![1, 2]);
    assert_eq!(r.shape(&format!("{g}/pos")).unwrap(), vec![2, 2]);
    let pos = r.read_all_f64(&format!("{g}/pos")).unwrap();
    let rows = particle_csv_rows(&part);
    for (k, id) in ids.iter().enumerate() {
        let row = rows
            .iter()
            .find(|r| r[0] as u64 == 200 && r[2] as u64 == *id)
            .expect("a particles.csv row at step 200");
        assert_eq!(pos[2 * k].to_bits(), row[3].to_bits(), "x of particle {id}");
        assert_eq!(
            pos[2 * k + 1].to_bits(),
            row[4].to_bits(),
            "y of particle {id}"
        );
    }
    let keys = r.read_all_u64(&format!("{g}/pair_history/keys")).unwrap();
    assert_eq!(
        keys,
        vec![1, 2],
        "the pressed pair is in contact at step 200"
    );
    drop(r);
    let script = format!(
        "import h5py\nf = h5py.File({:?}, 'r')\ng = f[{g:?}]\n\
         print(g['pos'].shape, g['pos'].dtype, g['pair_history/keys'].shape, \
         g['pair_history/keys'].dtype, float(abs(g['pair_history/spring'][...]).max()) > 1e-4)",
        ck.to_str().unwrap()
    );
    let Some(txt) = h5py_script(
        "checkpoint_particle_state_is_typed_arrays_h5py_reads",
        &script,
    ) else {
        return;
    };
    assert_eq!(txt.trim(), "(2, 2) float64 (1, 2) uint64 True");
}

/// Broke (would break): format 3 changed how the particle state is stored; checkpoints
/// of format 2 must still continue a run. The format-2 fixture of the pressed pair at
/// step 200 reads into the same state, bit for bit, as today's format-3 checkpoint of that
/// step, and a run restarted from it ends as the uninterrupted run does.
#[test]
fn format_2_checkpoint_still_restarts_like_a_format_3_one() {
    let (d, case) = write_case("ch-format2", PRESSED_PAIR);
    let (full, part, old) = (d.join("full"), d.join("part"), d.join("old"));
    run_ok(1, &case, &full, &[]);
    run_ok(1, &case, &part, &["--set", "time.end=0.04"]);
    let fixture = format2_fixture("pressed_pair_step200.h5");
    let json = checkpoint_state(&fixture);
    let typed = checkpoint_state(&checkpoint(&part, 200));
    assert!(json.dem == typed.dem, "DEM state: format 2 and 3 differ");
    let load_bits = |s: &CouplingState| {
        s.loads
            .iter()
            .flat_map(|l| {
                [
                    l.force[0].to_bits(),
                    l.force[1].to_bits(),
                    l.torque.to_bits(),
                ]
            })
            .collect::<Vec<u64>>()
    };
    assert_eq!(load_bits(&json), load_bits(&typed), "loads differ");
    let inside_bits = |s: &CouplingState| {
        s.inside_prev.as_ref().map(|v| {
            v.iter()
                .flatten()
                .map(|x| x.to_bits())
                .collect::<Vec<u64>>()
        })
    };
    assert_eq!(
        inside_bits(&json),
        inside_bits(&typed),
        "inside sums differ"
    );
    assert_eq!(json.n_sub, typed.n_sub);
    assert!(pair_spring(&typed).is_some_and(|s| s > 1e-4));
    run_ok(2, &case, &old, &["--restart", fixture.to_str().unwrap()]);
    let step = last_step(&full);
    assert_eq!(step, last_step(&old));
    let (fa, fb) = (read_fields(&full, step), read_fields(&old, step));
    assert!(
        bits(&fa.u) == bits(&fb.u),
        "u differs after the format-2 restart"
    );
    assert!(
        bits(&fa.rho) == bits(&fb.rho),
        "rho differs after the format-2 restart"
    );
    let end = |dir: &Path| -> Vec<Vec<u64>> {
        particle_csv_rows(dir)
            .into_iter()
            .filter(|r| r[0] as u64 == STEPS_PAIR)
            .map(|r| r.iter().map(|x| x.to_bits()).collect())
            .collect()
    };
    assert_eq!(end(&full), end(&old), "the particles at the end differ");
}

/// Broke (would break): a damaged typed state must be refused naming the dataset, not
/// loaded. One value of `particle_state/vel` changed in place (the file stays a valid
/// HDF5 file): the restart fails with one line naming `particle_state/vel`.
#[test]
fn damaged_typed_particle_state_is_refused_naming_the_dataset() {
    let (d, case) = write_case("ch-typed-bad", PRESSED_PAIR);
    let part = d.join("part");
    run_ok(1, &case, &part, &["--set", "time.end=0.04"]);
    let ck = checkpoint(&part, 200);
    let script = format!(
        "import h5py\nf = h5py.File({:?}, 'r+')\nd = f['particle_state/vel']\nv = d[...]\n\
         v[0, 0] += 1e-9\nd[...] = v\nf.close()",
        ck.to_str().unwrap()
    );
    if h5py_script(
        "damaged_typed_particle_state_is_refused_naming_the_dataset",
        &script,
    )
    .is_none()
    {
        return;
    }
    let o = mpirun(
        1,
        1,
        &[
            "run",
            case.to_str().unwrap(),
            "--out",
            d.join("again").to_str().unwrap(),
            "--restart",
            ck.to_str().unwrap(),
        ],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("particle_state/vel"), "{err}");
}

/// Run `script` with the test Python (h5py): its standard output, or `None` after
/// recording `test` as skipped when the environment has no h5py (scripts/test installs
/// it); any failure of the script itself fails the test.
fn h5py_script(test: &str, script: &str) -> Option<String> {
    if !python_imports(test, "h5py") {
        return None;
    }
    let o = std::process::Command::new(python())
        .args(["-c", script])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Some(String::from_utf8_lossy(&o.stdout).into_owned())
}
