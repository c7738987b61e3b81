//! Single-process tests of `polylbm::io` (MPI singleton, one rank): a field snapshot round
//! trip, the XDMF index checked item by item against the HDF5 files it references, the
//! restart re-creation of the index, and byte-identical CSV output. Multi-rank runs are
//! tested by launching the binary under mpirun.

use std::collections::HashMap;
use std::path::Path;

use polylbm::io::*;

const NX: usize = 6;
const NY: usize = 4;

fn rho_at(y: usize, x: usize) -> f64 {
    998.0 + 0.25 * (y * NX + x) as f64
}

fn u_at(y: usize, x: usize, c: usize) -> f64 {
    1e-3 * ((y * NX + x) * 2 + c) as f64 - 0.007
}

/// The attributes of an XML start tag, e.g. `Dimensions="1 4 6"`.
fn tag_attrs(tag: &str) -> HashMap<String, String> {
    let mut out = HashMap::new();
    let mut rest = tag;
    while let Some(eq) = rest.find("=\"") {
        let key = rest[..eq].rsplit([' ', '<']).next().unwrap().to_string();
        let after = &rest[eq + 2..];
        let end = after.find('"').unwrap();
        out.insert(key, after[..end].to_string());
        rest = &after[end + 1..];
    }
    out
}

fn dims(s: &str) -> Vec<usize> {
    s.split_whitespace().map(|d| d.parse().unwrap()).collect()
}

/// Every `<DataItem ...>text</DataItem>` leaf: (attributes, text).
fn leaf_items(xml: &str) -> Vec<(HashMap<String, String>, String)> {
    let mut out = Vec::new();
    for (i, _) in xml.match_indices("<DataItem ") {
        let tag_end = i + xml[i..].find('>').unwrap();
        let next = i + 1 + xml[i + 1..].find('<').unwrap();
        if xml[next..].starts_with("</DataItem>") {
            out.push((
                tag_attrs(&xml[i..tag_end]),
                xml[tag_end + 1..next].trim().to_string(),
            ));
        }
    }
    out
}

/// Checks every HDF reference, HyperSlab and Mixed topology of `fields.xdmf` against the files.
fn check_xdmf_against_files(dir: &Path) {
    let xml = std::fs::read_to_string(dir.join("fields.xdmf")).unwrap();
    assert!(xml.contains("GridType=\"Collection\" CollectionType=\"Temporal\""));
    let items = leaf_items(&xml);
    let mut n_hdf = 0;
    let mut n_slabs = 0;
    for (k, (attrs, text)) in items.iter().enumerate() {
        if attrs.get("Format").map(String::as_str) != Some("HDF") {
            continue;
        }
        n_hdf += 1;
        let (file, dataset) = text.split_once(":/").unwrap();
        let r = H5Reader::open_serial(dir.join(file)).unwrap();
        let shape = r.shape(dataset).unwrap();
        let declared = dims(&attrs["Dimensions"]);
        // Leading 1s (the one-cell z axis) aside, the declared shape is the dataset's.
        let trimmed: Vec<usize> = declared.iter().copied().skip_while(|&d| d == 1).collect();
        let shape_trimmed: Vec<usize> = shape.iter().copied().skip_while(|&d| d == 1).collect();
        assert_eq!(
            trimmed, shape_trimmed,
            "{text}: declared {declared:?}, file {shape:?}"
        );
        // A HyperSlab's source must have exactly the dataset's rank; its selection must fit.
        let prev = k.checked_sub(1).map(|p| &items[p].0);
        let after_selection = prev.is_some_and(|a| {
            a.get("Format").map(String::as_str) == Some("XML")
                && dims(&a["Dimensions"]).len() == 2
                && dims(&a["Dimensions"])[0] == 3
        });
        if after_selection {
            let sel = dims(&items[k - 1].1);
            let rank = shape.len();
            n_slabs += 1;
            assert_eq!(declared, shape, "{text}: HyperSlab source rank");
            assert_eq!(sel.len(), 3 * rank, "{text}: HyperSlab selection size");
            for a in 0..rank {
                let (start, stride, count) = (sel[a], sel[rank + a], sel[2 * rank + a]);
                assert!(
                    start + (count - 1) * stride < shape[a],
                    "{text}: slab out of range"
                );
            }
        }
        if dataset == "particles/topology" {
            let mut r = r;
            let topo = r.read_all_i64(dataset).unwrap();
            let n_vert = r.shape("particles/vertices").unwrap()[0] as i64;
            let (mut i, mut cells) = (0, 0);
            while i < topo.len() {
                assert_eq!(topo[i], 3, "polygon cell type");
                let n = topo[i + 1] as usize;
                assert!(n >= 3);
                assert!(topo[i + 2..i + 2 + n]
                    .iter()
                    .all(|&v| (0..n_vert).contains(&v)));
                i += 2 + n;
                cells += 1;
            }
            assert_eq!(i, topo.len());
            let n_ids = r.shape("particles/ids").unwrap()[0];
            assert_eq!(cells, n_ids);
            assert!(xml.contains(&format!("NumberOfElements=\"{n_ids}\"")));
        }
    }
    assert!(n_hdf > 0);
    assert!(n_slabs >= 2, "the u components' HyperSlabs were not found");
}

#[test]
fn field_snapshots_round_trip_on_one_rank() {
    let universe = mpi::initialize().expect("MPI initialises once");
    let world = universe.world();
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");

    let mut rho = Vec::new();
    let mut u = Vec::new();
    for y in 0..NY {
        for x in 0..NX {
            rho.push(rho_at(y, x));
            u.extend([u_at(y, x, 0), u_at(y, x, 1)]);
        }
    }
    let ids = [1u64, 5];
    let offsets = [0u64, 4, 10];
    let verts: Vec<f64> = (0..20).map(|i| 1e-4 * i as f64).collect();
    let mut output = FieldOutput::new(&world, &out_dir).unwrap();
    for step in [0u64, 5, 10] {
        let snap = FieldSnapshot {
            case_name: "roundtrip",
            step,
            time: 2e-5 * step as f64,
            dt: 2e-5,
            h: 1e-4,
            origin: [0.5e-4, 0.5e-4],
            nx: NX,
            ny: NY,
            y0: 0,
            ny_local: NY,
            rho: &rho,
            u: &u,
            git_revision: "deadbeef",
            ranks: 1,
            threads: 1,
            particles: if step == 5 {
                ParticlePolygons::default()
            } else {
                ParticlePolygons {
                    ids: &ids,
                    offsets: &offsets,
                    vertices: &verts,
                }
            },
            derived: Default::default(),
            case: Default::default(),
        };
        let path = output.write(&world, &snap).unwrap();
        assert_eq!(path, out_dir.join(field_file_name(step)));
    }

    // Data and attributes read back.
    let mut r = H5Reader::open(&world, out_dir.join("fields_00000010.h5")).unwrap();
    assert_eq!(r.read_rows_f64("rho", 0, NY).unwrap(), rho);
    assert_eq!(
        r.read_rows_f64("u", 1, 2).unwrap(),
        u[2 * NX..6 * NX].to_vec()
    );
    assert!(r.last_transfer_mode().unwrap().is_collective());
    assert_eq!(r.attr_f64("/", "time").unwrap(), 2e-4);
    assert_eq!(r.attr_f64("/", "h").unwrap(), 1e-4);
    assert_eq!(r.attr_u64("/", "threads").unwrap(), 1);
    assert_eq!(r.attr_str("/", "case_name").unwrap(), "roundtrip");
    assert_eq!(r.attr_str("rho", "units").unwrap(), "kg/m^3");
    assert_eq!(r.read_all_f64("particles/vertices").unwrap(), verts);
    drop(r);

    // No temporary files; the index lists all three and matches the files.
    let names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
    check_xdmf_against_files(&out_dir);
    let xml = std::fs::read_to_string(out_dir.join("fields.xdmf")).unwrap();
    assert_eq!(xml.matches("<Time ").count(), 3);
    assert_eq!(xml.matches("TopologyType=\"Mixed\"").count(), 2);

    // Restart from step 5: the index is re-created from the files, without step 10.
    let resumed = FieldOutput::resume(&world, &out_dir, 5).unwrap();
    assert_eq!(resumed.series().snapshots().len(), 2);
    let xml5 = std::fs::read_to_string(out_dir.join("fields.xdmf")).unwrap();
    assert_eq!(xml5.matches("<Time ").count(), 2);
    let mut full = XdmfSeries::from_dir(&out_dir).unwrap();
    assert_eq!(
        full.to_xml(),
        xml,
        "re-created index differs from the one written live"
    );
    full.truncate_after(5);
    assert_eq!(full.to_xml(), xml5);

    // A failed write leaves the previous file intact and no temporary file.
    let before = std::fs::read(out_dir.join("fields_00000010.h5")).unwrap();
    let bad = FieldSnapshot {
        case_name: "roundtrip",
        step: 10,
        time: 0.0,
        dt: 1.0,
        h: 1.0,
        origin: [0.0, 0.0],
        nx: NX,
        ny: NY,
        y0: 0,
        ny_local: NY,
        rho: &rho[1..],
        u: &u,
        git_revision: "",
        ranks: 1,
        threads: 1,
        particles: ParticlePolygons::default(),
        derived: Default::default(),
        case: Default::default(),
    };
    let err = write_fields(&world, &out_dir, &bad).unwrap_err();
    assert!(err.to_string().contains("fields_00000010.h5"), "{err}");
    assert_eq!(
        std::fs::read(out_dir.join("fields_00000010.h5")).unwrap(),
        before
    );

    // An unwritable output directory is reported early, naming it.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, b"x").unwrap();
    let err = FieldOutput::new(&world, blocker.join("sub")).err().unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("not writable") && msg.contains("file/sub"),
        "{msg}"
    );
}

#[test]
fn particle_csv_is_byte_identical_across_runs() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let p = dir.path().join(name);
        let mut csv = ParticleCsv::create(&p).unwrap();
        for step in 0..3u64 {
            let rows: Vec<ParticleRow> = (0..4u64)
                .rev()
                .map(|id| ParticleRow {
                    id,
                    x: 0.1 * id as f64 + 1e-3 * step as f64,
                    y: (id as f64).sqrt(),
                    theta: 1.0 / 3.0,
                    omega: -2.5e-17,
                    ..Default::default()
                })
                .collect();
            csv.append(step * 100, step as f64 * 0.01, &rows).unwrap();
        }
        std::fs::read(&p).unwrap()
    };
    let a = run("a.csv");
    assert_eq!(a, run("b.csv"));
    let text = String::from_utf8(a).unwrap();
    assert!(text.starts_with("step,time,id,x,y,theta,vx,vy,omega,fx,fy,torque\n"));
    assert_eq!(text.lines().count(), 13);
    // Within a sample, rows are in id order.
    assert!(text.lines().nth(1).unwrap().starts_with("0,0e0,0,"));
    assert!(text.lines().nth(4).unwrap().starts_with("0,0e0,3,"));
}

#[test]
fn summary_json_is_written_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("summary.json");
    let s = RunSummary {
        row_starts: Vec::new(),
        row_resplits: 0,
        stage_seconds: Vec::new(),
        case_name: "c".into(),
        steps: 3,
        simulated_time_s: 1e-3,
        wall_time_s: 0.5,
        mlups: 1.25,
        ranks: 1,
        threads: 2,
        mass_drift: 0.0,
        ended_normally: true,
        message: Some("ok".into()),
        ibm_forcing: None,
    };
    write_summary(&p, &s).unwrap();
    assert_eq!(RunSummary::read(&p).unwrap(), s);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
