//! Shared helpers of the integration tests: run the `polylbm` binary (alone or under
//! `mpirun`) and read what it wrote.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_polylbm")
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("polylbm-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Path of a file in `cases/`.
pub fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(name)
}

/// Run `polylbm ARGS` directly (one rank), with `threads` rayon threads.
pub fn polylbm(args: &[&str], threads: usize) -> Output {
    Command::new(exe())
        .args(args)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .env("POLYLBM_LOG", "warn")
        .output()
        .expect("cannot start polylbm")
}

/// Run `mpirun -n RANKS polylbm ARGS` with `threads` rayon threads per rank.
pub fn mpirun(ranks: usize, threads: usize, args: &[&str]) -> Output {
    mpirun_command(ranks, threads, args)
        .output()
        .expect("cannot start mpirun")
}

/// The command `mpirun -n RANKS polylbm ARGS` with `threads` rayon threads per rank and
/// `POLYLBM_LOG=warn` (both exported to the ranks; override them with `.env`), to run,
/// spawn or give more environment to.
pub fn mpirun_command(ranks: usize, threads: usize, args: &[&str]) -> Command {
    let mut c = Command::new("mpirun");
    c.args(["-n", &ranks.to_string(), "--bind-to", "none"]);
    if ranks > 2 {
        c.arg("--oversubscribe");
    }
    c.args(["-x", "RAYON_NUM_THREADS", "-x", "POLYLBM_LOG"])
        .arg(exe())
        .args(args)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .env("POLYLBM_LOG", "warn")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1");
    c
}

/// Poll every `every` until `ready()` holds, for a mark the process under test writes (a
/// file, a row); panics naming `what` if it is not reached in 120 s. The bound only fails a
/// run that never gets there: no test result depends on how long the wait took.
pub fn wait_until(what: &str, every: std::time::Duration, mut ready: impl FnMut() -> bool) {
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !ready() {
        assert!(
            std::time::Instant::now() < give_up,
            "not reached in 120 s: {what}"
        );
        std::thread::sleep(every);
    }
}

/// Panic with the process's output unless it succeeded.
pub fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "polylbm failed ({}):\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Fields of one snapshot: (nx, ny, rho[ny*nx], u[ny*nx*2]) in SI units.
pub struct Snapshot {
    pub nx: usize,
    pub ny: usize,
    pub rho: Vec<f64>,
    pub u: Vec<f64>,
}

/// Read `fields_<step>.h5` from `dir`.
pub fn read_fields(dir: &Path, step: u64) -> Snapshot {
    let path = dir.join(polylbm::io::field_file_name(step));
    let mut r = polylbm::io::H5Reader::open_serial(&path).unwrap_or_else(|e| panic!("{e}"));
    let shape = r.shape("rho").unwrap();
    let rho = r.read_all::<f64>("rho").unwrap();
    let u = r.read_all::<f64>("u").unwrap();
    Snapshot {
        nx: shape[1],
        ny: shape[0],
        rho,
        u,
    }
}

/// The last snapshot's step in `dir`.
pub fn last_step(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| polylbm::io::fields::parse_field_file_name(e.ok()?.file_name().to_str()?))
        .max()
        .expect("no fields_*.h5 written")
}

/// `summary.json` of a run.
pub fn summary(dir: &Path) -> polylbm::io::RunSummary {
    polylbm::io::RunSummary::read(dir.join("summary.json")).unwrap()
}

/// Two polygons (a 16-gon and a concave star) falling side by side in a small box: they
/// drift together, touch and slide, crossing slab faces on 2 and 3 ranks (the box has 60
/// rows: 20-row slabs on 3 ranks, thinner than the particles' 25-row diameter).
pub const TWO_PARTICLES: &str = r#"
name = "two"
[domain]
lx = 0.006
ly = 0.012
h = 2.0e-4
[fluid]
rho = 1000.0
nu = 1.0e-5
tau = 0.8
[time]
end = 0.1
[output]
interval = 0.05
particle_interval = 0.005
[ibm]
kernel = "roma3"
[dem]
contact_law = "hertz"
kn = 1.0e7
kt = 1.0e6
friction = 0.3
restitution = 0.5
gravity = [1.0, -9.81]
[[particles]]
id = 1
shape = { kind = "disk", radius = 0.0012, sides = 16 }
position = [0.0016, 0.007]
density = 2000.0
[[particles]]
id = 2
shape = { kind = "star", points = 4, outer = 0.0014, inner = 0.0008 }
position = [0.0044, 0.0075]
angle = 0.3
density = 2500.0
"#;

/// 30 × 60 cells of 0.1 mm, walls left/right, periodic bottom/top; a disk (5 cells radius)
/// 0.8 mm above the bottom moving down at 3 cm/s, and a pentagon higher up, both falling
/// Shared by tests/particles_periodic.rs (which turns checkpoints off) and
/// tests/contact_history.rs (periodic restart).
pub const PERIODIC_FALL: &str = r#"
name = "periodic_fall"
[domain]
lx = 0.003
ly = 0.006
h = 1.0e-4
[fluid]
rho = 1000.0
nu = 1.0e-5
tau = 0.8
[boundary]
left = { type = "wall" }
right = { type = "wall" }
bottom = { type = "periodic" }
top = { type = "periodic" }
[time]
end = 0.04
[output]
interval = 0.04
particle_interval = 0.001
[ibm]
kernel = "roma3"
[dem]
contact_law = "hertz"
kn = 1.0e7
kt = 1.0e6
friction = 0.3
restitution = 0.5
gravity = [0.0, -9.81]
[[particles]]
id = 1
shape = { kind = "disk", radius = 0.0005, sides = 16 }
position = [0.0012, 0.0008]
velocity = [0.0, -0.03]
density = 3000.0
[[particles]]
id = 2
shape = { kind = "regular", sides = 5, radius = 0.0005 }
position = [0.0019, 0.0036]
angle = 0.2
density = 2500.0
"#;

/// The rows of `DIR/particles.csv` as numbers (header skipped), in file order.
#[allow(dead_code)]
pub fn particle_csv_rows(dir: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(dir.join("particles.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Write `text` as a case file in a fresh scratch dir and `polylbm run` it (one rank,
/// `threads` threads) with `--set` overrides; returns the process output and the output
/// directory.
pub fn run_case_text(tag: &str, text: &str, sets: &[&str], threads: usize) -> (Output, PathBuf) {
    let dir = scratch(tag);
    let case = dir.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let out = dir.join("out");
    let mut args = vec![
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    (polylbm(&args, threads), out)
}

/// Write `text` as a case file in a fresh scratch dir named after `tag` and run it under
/// `mpirun` on `ranks` ranks (1 thread each); panics if the run fails, returns the output
/// directory.
pub fn mpirun_case_text(tag: &str, text: &str, ranks: usize) -> PathBuf {
    let dir = scratch(tag);
    let case = dir.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let out = dir.join("out");
    let o = mpirun(
        ranks,
        1,
        &[
            "run",
            case.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_ok(&o);
    out
}

/// Run the case file `case` under `mpirun` on `ranks` ranks (1 thread each) with `--set`
/// overrides, output in a scratch directory named after `tag`; returns (particles.csv,
/// the last field snapshot) and summary.json. Panics if the run fails.
pub fn run_particle_case(
    tag: &str,
    case: &Path,
    sets: &[&str],
    ranks: usize,
) -> ((String, Snapshot), polylbm::io::RunSummary) {
    run_particle_case_threads(tag, case, sets, ranks, 1)
}

/// [`run_particle_case`] with `threads` rayon threads per rank.
pub fn run_particle_case_threads(
    tag: &str,
    case: &Path,
    sets: &[&str],
    ranks: usize,
    threads: usize,
) -> ((String, Snapshot), polylbm::io::RunSummary) {
    let out = scratch(&format!("{tag}-{ranks}r{threads}t")).join("out");
    let mut args: Vec<String> = vec![
        "run".into(),
        case.to_str().unwrap().into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    for s in sets {
        args.push("--set".into());
        args.push((*s).into());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = mpirun(ranks, threads, &refs);
    assert_ok(&o);
    let csv = std::fs::read_to_string(out.join("particles.csv")).unwrap();
    ((csv, read_fields(&out, last_step(&out))), summary(&out))
}

/// The bits of every value (for bit-for-bit comparisons with a readable failure).
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Record that test `name` could not run and why, then return (the caller returns too).
///
/// The line `name: reason` is appended to the file named by `POLYLBM_SKIP_LOG` (set by
/// `scripts/test`; `target/test-skips.log` when unset) and printed to stderr. `scripts/test`
/// counts these lines in its closing summary, and with `CI=true` fails the run for any
/// skip whose test name is not listed in `tests/allowed-skips.txt` with its reason.
pub fn skip(name: &str, reason: &str) {
    use std::io::Write;
    let log = std::env::var_os("POLYLBM_SKIP_LOG")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("target")
                .join("test-skips.log")
        });
    if let Some(p) = log.parent() {
        let _ = std::fs::create_dir_all(p);
    }
    let line = format!("{name}: {}\n", reason.replace('\n', " "));
    eprint!("SKIPPED {line}");
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)
        .and_then(|mut f| f.write_all(line.as_bytes()))
        .unwrap_or_else(|e| panic!("cannot record the skip of {name} in {}: {e}", log.display()));
}

/// The Python interpreter that has the packages of `scripts/requirements.txt`: the
/// virtual environment `scripts/test` makes (`POLYLBM_PYTHON`), else `python3`.
pub fn python() -> String {
    std::env::var("POLYLBM_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Whether [`python`] can `import modules` (e.g. `"numpy, h5py"`); if it cannot, or cannot
/// start, `test` is recorded as skipped with the reason ([`skip`]) and the caller returns.
pub fn python_imports(test: &str, modules: &str) -> bool {
    let py = python();
    match Command::new(&py)
        .args(["-c", &format!("import {modules}")])
        .output()
    {
        Ok(o) if o.status.success() => true,
        Ok(o) => {
            skip(
                test,
                &format!(
                    "{py} cannot import {modules} (set POLYLBM_PYTHON to the venv of \
                     scripts/requirements.txt, which scripts/test makes): {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                ),
            );
            false
        }
        Err(e) => {
            skip(test, &format!("cannot start {py}: {e}"));
            false
        }
    }
}
