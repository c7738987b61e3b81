//! Time-dependent driving and absorbing layers (issue #22, items 3 and 4): bad input names
//! the key, `polylbm check` describes both, restart and rank counts keep the bits, and a
//! sinusoidal inlet reaches the interior in phase (cases/inlet_sine.toml and
//! `scripts/check_case.py inlet_phase`). The Womersley profiles are tests/womersley.rs.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

/// A channel (x: inlet → outlet, y: walls) with every time-dependent input at once: a
/// sine inlet with a ramp, a moving top wall following a table, a sine body force, a
/// sponge at both open sides. 40 × 16 cells, h = 1e-4 m, ν = 1e-3 m²/s, τ = 0.8: Δt = 1e-6 s.
const DRIVEN: &str = r#"
name = "driven"
[domain]
lx = 0.004
ly = 0.0016
h = 1.0e-4
[fluid]
rho = 1000.0
nu = 1.0e-3
tau = 0.8
collision = "trt"
body_force = [50.0, 0.0]
body_force_waveform = { kind = "sine", period = 2.0e-4, amplitude = 1.0, phase = 0.3 }
[boundary]
left = { type = "velocity_inlet", velocity = [1.0, 0.0], profile = "parabolic", ramp = 5.0e-5, waveform = { kind = "sine", period = 1.0e-4, mean = 1.0, amplitude = 0.5 } }
right = { type = "pressure_outlet" }
bottom = { type = "wall" }
top = { type = "moving_wall", velocity = [0.5, 0.0], waveform = { kind = "table", points = [[0.0, 0.0], [1.0e-4, 1.0], [2.0e-4, -1.0]] } }
sponge = { width = 8, strength = 0.3, sides = ["left", "right"] }
[time]
end = 4.0e-4
[output]
interval = 0.0
progress = "off"
"#;

/// `polylbm check` on the case text with overrides: (ok, stdout, stderr).
fn check(text: &str, sets: &[&str], json: bool) -> (bool, String, String) {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = scratch(&format!("driving-check-{k}"));
    let path = dir.join("case.toml");
    std::fs::write(&path, text).unwrap();
    let mut args = vec!["check"];
    if json {
        args.push("--json");
    }
    args.push(path.to_str().unwrap());
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    let o = polylbm(&args, 1);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    );
    assert!(!err.contains("panicked"), "panic: {err}");
    (o.status.success(), out, err)
}

#[test]
fn bad_waveforms_and_sponges_are_refused_naming_the_key() {
    for (sets, needle) in [
        (
            vec!["fluid.body_force_waveform.period=0"],
            "fluid.body_force_waveform",
        ),
        (
            vec!["boundary.top.waveform.points=[[1.0, 0.0], [0.5, 1.0]]"],
            "boundary.top.waveform",
        ),
        (
            vec!["boundary.top.waveform.points=[]"],
            "boundary.top.waveform",
        ),
        // serde names the side (its tagged enum holds the waveform) and the variant.
        (
            vec!["boundary.left.waveform.kind=\"square\""],
            "boundary.left`: unknown variant `square`",
        ),
        (
            vec!["boundary.sponge.strength=1.5"],
            "boundary.sponge.strength",
        ),
        (vec!["boundary.sponge.width=0"], "boundary.sponge.width"),
        (vec!["boundary.sponge.width=21"], "boundary.sponge.width"),
        (
            vec!["boundary.sponge.sides=[\"top\"]"],
            "boundary.sponge.sides",
        ),
        (
            vec!["boundary.sponge.sides=[\"front\"]"],
            "boundary.sponge.sides",
        ),
        (vec!["boundary.sponge.depth=3"], "boundary.sponge.depth"),
    ] {
        let (ok, _, err) = check(DRIVEN, &sets, false);
        assert!(!ok, "accepted {sets:?}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{sets:?}: expected one line, got: {err}");
        assert!(lines[0].starts_with("error: "), "{err}");
        assert!(
            lines[0].contains(needle),
            "{sets:?}: `{needle}` not named: {err}"
        );
    }
}

#[test]
fn check_describes_the_waveforms_and_the_sponge_in_text_and_json() {
    let (ok, out, err) = check(DRIVEN, &[], false);
    assert!(ok, "{err}");
    assert!(
        out.contains("waveform × (1 + 0.5·sin(2π t/0.0001 s + 0))"),
        "{out}"
    );
    assert!(
        out.contains("waveform × table of 3 (t, value) points"),
        "{out}"
    );
    assert!(out.contains("body force wave"), "{out}");
    assert!(
        out.contains("sponge          8 cells at left, right, σ = 0.3"),
        "{out}"
    );
    let (ok, out, err) = check(DRIVEN, &[], true);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["sponge"]["width"], 8);
    assert_eq!(v["sponge"]["sides"], serde_json::json!(["left", "right"]));
    assert_eq!(v["waveforms"]["left"]["kind"], "sine");
    assert_eq!(v["waveforms"]["top"]["points"][2][1], -1.0);
    assert_eq!(v["waveforms"]["body_force"]["phase"], 0.3);
    // The Mach estimate sees the waveform's peak: 1.5 × 1 m/s at the inlet.
    assert!(
        (v["u_max"].as_f64().unwrap() - 1.5).abs() < 1e-12,
        "{}",
        v["u_max"]
    );
    // An empty side list switches the sponge off (the command-line way to compare).
    let (ok, out, _) = check(DRIVEN, &["boundary.sponge.sides=[]"], false);
    assert!(ok && out.contains("sponge          none"), "{out}");
}

#[test]
fn driven_case_restarts_and_splits_to_the_same_bits() {
    // The waveforms depend on the step number and Δt only, the sponge on the global cell:
    // 1 rank straight through, 3 ranks straight through and 1 rank to half time then 2
    // ranks on from its checkpoint give the same fields, to the bit.
    let dir = scratch("driving-restart");
    let case = dir.join("case.toml");
    std::fs::write(&case, DRIVEN).unwrap();
    let c = case.to_str().unwrap();
    let run = |out: &Path, ranks: usize, end: &str, restart: bool| {
        let o = out.to_str().unwrap();
        let end = format!("time.end={end}");
        let mut args = vec!["run", c, "--out", o, "--set", &end];
        if restart {
            args.extend(["--restart", "latest"]);
        }
        assert_ok(&mpirun(ranks, 1, &args));
    };
    let (one, three, split) = (dir.join("one"), dir.join("three"), dir.join("split"));
    run(&one, 1, "4.0e-4", false);
    run(&three, 3, "4.0e-4", false);
    run(&split, 1, "2.0e-4", false);
    run(&split, 2, "4.0e-4", true);
    let step = last_step(&one);
    assert!(step > 100, "{step} steps");
    let a = read_fields(&one, step);
    for other in [&three, &split] {
        let b = read_fields(other, step);
        assert!(
            bits(&a.rho) == bits(&b.rho),
            "rho differs in {}",
            other.display()
        );
        assert!(bits(&a.u) == bits(&b.u), "u differs in {}", other.display());
    }
    // The driving did something: the top wall's table drives the fluid back at the end.
    let top_row = (a.ny - 1) * a.nx;
    assert!(a.u[(top_row + a.nx / 2) * 2] < 0.0, "top row u_x");
}

#[test]
fn sinusoidal_inlet_reaches_the_interior_in_phase() {
    // cases/inlet_sine.toml (≈ 3 s): the probe's fitted phase within 0.01 rad of the
    // inlet's, amplitude within 1 % of the standing-wave factor cos(k(L − x))/cos(kL)
    // (the case header derives both).
    if !python_imports(
        "sinusoidal_inlet_reaches_the_interior_in_phase",
        "numpy, h5py",
    ) {
        return;
    }
    let py = python();
    let out = scratch("inlet-sine").join("out");
    let c = case("inlet_sine.toml");
    let args = [
        "run",
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "output.progress=\"off\"",
    ];
    assert_ok(&polylbm(&args, 1));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/check_case.py");
    let o = Command::new(&py)
        .arg(&script)
        .args(["inlet_phase", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{text}");
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("PASS  phase"), "{text}");
    // The check can fail: the measured phase is not exactly the inlet's (−9e-4 rad).
    let o = Command::new(&py)
        .arg(&script)
        .args(["inlet_phase", out.to_str().unwrap(), "--phase-tol", "1e-6"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "a 1e-6 rad tolerance passed");
}
