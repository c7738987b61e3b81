//! `particles.h5`: the particle time series as arrays and the energy budget (issue #23,
//! item 2): the budget of an elastic DEM collision is constant, the arrays are those of
//! `particles.csv`, a restart continues the file bit for bit, and a coupled run's budget
//! closes (the fluid's work accounts for what the particles gain) on any rank count.

mod common;
use common::*;
use std::path::Path;

/// The datasets of `particles.h5` in `dir`: (name, values) in a fixed order.
fn read_series(dir: &Path) -> Vec<(String, Vec<f64>)> {
    let f = hdf5::File::open(dir.join("particles.h5")).expect("particles.h5");
    let mut out = Vec::new();
    let steps: Vec<u64> = f.dataset("step").unwrap().read_raw().unwrap();
    out.push(("step".into(), steps.iter().map(|&s| s as f64).collect()));
    for name in polylbm::io::series::PARTICLE_FIELDS
        .iter()
        .chain(["time"].iter())
    {
        out.push((
            name.to_string(),
            f.dataset(name).unwrap().read_raw().unwrap(),
        ));
    }
    for name in polylbm::io::series::ENERGY_FIELDS {
        let v = f
            .dataset(&format!("energy/{name}"))
            .unwrap()
            .read_raw()
            .unwrap();
        out.push((format!("energy/{name}"), v));
    }
    out
}

fn get<'a>(s: &'a [(String, Vec<f64>)], name: &str) -> &'a [f64] {
    &s.iter().find(|(n, _)| n == name).unwrap().1
}

/// Two hexagons (circumradius 1 cm, ρ = 1000 kg/m³) fly at each other at ±0.1 m/s, offset by
/// 4 mm (an oblique, spinning impact), no gravity, no walls: elastic Hertz law, no friction,
/// no tangential spring. `tests/dem_energy.rs` shows velocity Verlet conserves such a
/// collision's kinetic + contact energy to < 1e-6 with a resolved step.
const ELASTIC: &str = r#"
name = "elastic_pair"
[domain]
lx = 0.1
ly = 0.1
[fluid]
enabled = false
[time]
end = 0.25
dt = 1e-4
[output]
particle_interval = 1e-3
[checkpoint]
interval = 0.1
[dem]
contact_law = "hertz"
kn = 1.0e9
kt = 0.0
friction = 0.0
restitution = 1.0
n_sub = "auto"
dt_safety = 0.02          # 0.05 drifted by 2.2e-6
gravity = [0.0, 0.0]
walls = { bottom = false, top = false, left = false, right = false }
[[particles]]
id = 1
shape = { kind = "regular", sides = 6, radius = 0.01 }
position = [0.03, 0.048]
velocity = [0.1, 0.0]
density = 1000.0
[[particles]]
id = 2
shape = { kind = "regular", sides = 6, radius = 0.01 }
position = [0.07, 0.052]
angle = 0.3
velocity = [-0.1, 0.0]
density = 1000.0
"#;

/// Broke: `DemWorld::energy` was computed but never written, so a user could not see the
/// energy budget the contact law is chosen for. Kinetic + potential of an elastic collision
/// is constant to 1e-6 relative in the written series (the tolerance of
/// tests/dem_energy.rs), the collision happens (contact energy > 1 % of the total at its
/// peak), the kinetic energy moves between translation and rotation, and `dissipated` stays
/// below 1e-6 of the total.
#[test]
fn the_energy_budget_of_an_elastic_dem_collision_is_constant_in_particles_h5() {
    let (o, out) = run_case_text("series-elastic", ELASTIC, &[], 1);
    assert_ok(&o);
    let s = read_series(&out);
    let total = get(&s, "energy/total");
    assert!(total.len() >= 250, "{} samples", total.len());
    let e0 = total[0];
    // Two hexagons of area (3√3/2) R², m = ρ A, each ½ m (0.1 m/s)².
    let m = 1000.0 * 1.5 * 3f64.sqrt() * 1e-4;
    assert!((e0 - 2.0 * 0.5 * m * 0.01).abs() < 1e-9 * e0, "E0 {e0}");
    let drift = total
        .iter()
        .map(|e| (e - e0).abs() / e0)
        .fold(0.0, f64::max);
    assert!(drift < 1e-6, "energy drift {drift:.3e}");
    let contact = get(&s, "energy/contact");
    let peak = contact.iter().cloned().fold(0.0, f64::max);
    assert!(
        peak > 0.01 * e0,
        "no collision: peak contact energy {peak:.3e} of {e0:.3e}"
    );
    assert_eq!(*contact.last().unwrap(), 0.0, "the hexagons must separate");
    let rot = get(&s, "energy/rotational");
    assert!(
        *rot.last().unwrap() > 1e-3 * e0,
        "the oblique impact spins them: {rot:?}"
    );
    for (k, d) in get(&s, "energy/dissipated").iter().enumerate() {
        assert!(d.abs() < 1e-6 * e0, "sample {k}: dissipated {d:.3e}");
    }
    assert!(get(&s, "energy/fluid_work").iter().all(|&w| w == 0.0));
    // The arrays are `particles.csv`'s values (x of particle 2 in column 1).
    let rows = particle_csv_rows(&out);
    let x = get(&s, "x");
    let csv_x: Vec<f64> = rows.iter().map(|r| r[3]).collect();
    assert_eq!(x.len(), csv_x.len());
    assert_eq!(
        bits(x),
        bits(&csv_x),
        "particles.h5 x differs from particles.csv"
    );
}

/// A run stopped at its checkpoint (t = 0.1 s) and restarted gives a `particles.h5` equal,
/// bit for bit, to an uninterrupted run's; the rows after the checkpoint that the first
/// run wrote (it went on to 0.15 s) are dropped.
#[test]
fn a_restart_continues_particles_h5_bit_for_bit() {
    let (o, whole) = run_case_text("series-whole", ELASTIC, &[], 1);
    assert_ok(&o);
    let (o, part) = run_case_text(
        "series-part",
        ELASTIC,
        &["time.end=0.15", "checkpoint.at_end=false"],
        1,
    );
    assert_ok(&o);
    let ck = part.join("checkpoint_00001000.h5");
    assert!(ck.exists(), "no checkpoint at t = 0.1 s");
    let case = part.parent().unwrap().join("case.toml");
    let o = polylbm(
        &[
            "run",
            case.to_str().unwrap(),
            "--out",
            part.to_str().unwrap(),
            "--restart",
            ck.to_str().unwrap(),
        ],
        1,
    );
    assert_ok(&o);
    let (a, b) = (read_series(&whole), read_series(&part));
    for ((na, va), (_, vb)) in a.iter().zip(&b) {
        assert_eq!(bits(va), bits(vb), "{na} differs after the restart");
    }
}

/// A coupled run (two particles settling in a fluid, no contact in its 0.1 s): the budget
/// closes with the fluid's work, |dissipated| < 1e-6 of the energy the buoyant weight
/// released (velocity Verlet with a load held constant over the step integrates it as the
/// work counts it), and `particles.h5` is the same bits on 1 and 2 ranks.
#[test]
fn a_coupled_runs_budget_closes_with_the_fluid_work_on_any_rank_count() {
    let mut series = Vec::new();
    for ranks in [1, 2] {
        let out = mpirun_case_text(&format!("series-coupled-{ranks}"), TWO_PARTICLES, ranks);
        series.push(read_series(&out));
        if ranks == 1 {
            assert_case_attributes(&out);
        }
    }
    let s = &series[0];
    let gravity = get(s, "energy/gravity");
    let released = gravity[0] - gravity.last().unwrap();
    assert!(released > 0.0, "the particles did not fall");
    let work = get(s, "energy/fluid_work");
    assert!(
        *work.last().unwrap() < 0.0,
        "the fluid must brake the fall: {work:?}"
    );
    assert!(get(s, "energy/contact").iter().all(|&c| c == 0.0));
    for (k, d) in get(s, "energy/dissipated").iter().enumerate() {
        assert!(
            d.abs() < 1e-6 * released,
            "sample {k}: dissipated {d:.3e} of {released:.3e}"
        );
    }
    for ((name, a), (_, b)) in series[0].iter().zip(&series[1]) {
        assert_eq!(bits(a), bits(b), "{name} differs between 1 and 2 ranks");
    }
}

/// Broke: `particles.h5` carried no case (issue #23), so a reader could not tell which run
/// or which fluid it came from. It now holds the case text as run and the derived values,
/// as the field files do: `case` parses as TOML naming the case, and `tau`, `nu`,
/// `rho_fluid` equal the field file's attributes.
fn assert_case_attributes(dir: &Path) {
    let f = hdf5::File::open(dir.join("particles.h5")).expect("particles.h5");
    let text: hdf5::types::VarLenUnicode = f.attr("case").unwrap().read_scalar().unwrap();
    let parsed: toml::Table = text.as_str().parse().expect("the case attribute is TOML");
    assert!(parsed.contains_key("name"), "{text}");
    let fields = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            let n = p.file_name().unwrap().to_str().unwrap();
            n.starts_with("fields_") && n.ends_with(".h5")
        })
        .expect("a field file");
    let g = hdf5::File::open(fields).unwrap();
    for name in ["tau", "nu", "rho_fluid", "lattice_speed"] {
        let a: f64 = f.attr(name).unwrap().read_scalar().unwrap();
        let b: f64 = g.attr(name).unwrap().read_scalar().unwrap();
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{name}: particles.h5 {a}, fields {b}"
        );
    }
}
