//! DEM-only runs (`fluid.enabled = false`) go through the same driver as the others: they
//! write checkpoints, continue from one on any rank count bit for bit, and stop on SIGTERM
//! with a checkpoint and exit status 75 (EX_TEMPFAIL, `main.rs`). Also: a coupled run's
//! `summary.json` names every stage of the step, each with time where it must have run.

mod common;
use common::*;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

/// `cases/dem_pile.toml` to `end` s into `dir`, with `extra` arguments.
fn pile_args(dir: &str, end: f64, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "run",
        case("dem_pile.toml").to_str().unwrap(),
        "--out",
        dir,
        "--set",
        &format!("time.end={end}"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn run_mpi(ranks: usize, args: &[String]) {
    let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    assert_ok(&mpirun(ranks, 1, &refs));
}

/// The DEM state stored in a DEM-only checkpoint (the typed datasets of format 3).
fn dem_state(path: &std::path::Path) -> polylbm::dem::DemState {
    let r = polylbm::io::H5Reader::open_serial(path).unwrap();
    assert!(
        !r.exists("populations"),
        "a DEM-only checkpoint holds no fluid"
    );
    drop(r);
    polylbm::coupling::checkpoint::typed::read_dem_file(path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn dem_only_run_restarted_at_half_time_on_other_rank_counts_equals_the_uninterrupted_run() {
    // The lowest particles land at t ≈ 0.08 s (a 0.032 m fall under 9.81 m/s²): the
    // checkpoint at 0.1 s holds contact histories, so the restart must carry them.
    let full = scratch("dor-full");
    run_mpi(1, &pile_args(full.to_str().unwrap(), 0.2, &[]));
    let half = scratch("dor-half");
    let hs = half.to_str().unwrap();
    run_mpi(2, &pile_args(hs, 0.1, &[]));
    let ck = polylbm::io::checkpoint::list_checkpoints(&half);
    let (step, path) = ck
        .last()
        .expect("a checkpoint at the end of the first half");
    assert_eq!(*step, 1000, "checkpoint.at_end writes the last step's");
    let st = dem_state(path);
    assert!((st.time - 0.1).abs() < 1e-9, "DEM clock {} s", st.time);
    assert!(
        st.wall_history.iter().count() + st.pair_history.iter().count() > 0,
        "no contact at t = 0.1 s: the test would not exercise the contact histories"
    );
    run_mpi(3, &pile_args(hs, 0.2, &["--restart", "latest"]));
    let a = std::fs::read(full.join("particles.csv")).unwrap();
    let b = std::fs::read(half.join("particles.csv")).unwrap();
    assert!(
        a == b,
        "particles.csv differs between the uninterrupted run (1 rank) and the run \
         restarted at t = 0.1 s (2 ranks, then 3)"
    );
    let s = summary(&half);
    assert!(s.ended_normally && s.steps == 2000, "{s:?}");
}

#[test]
fn sigterm_on_a_dem_only_run_writes_a_checkpoint_and_exits_with_status_75() {
    let d = scratch("dor-term");
    // Far too long to finish; one progress line per step once the loop runs (after the
    // signal handlers are installed): the first one is the readiness mark.
    let args = pile_args(
        d.to_str().unwrap(),
        100.0,
        &[
            "--set",
            "output.progress=\"log\"",
            "--set",
            "output.log_every=1e-9",
        ],
    );
    let mut child = Command::new(exe())
        .args(&args)
        .env("RAYON_NUM_THREADS", "1")
        .env("POLYLBM_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = Vec::new();
    loop {
        let line = lines
            .next()
            .unwrap_or_else(|| panic!("the run ended before stepping: {seen:?}"))
            .unwrap();
        let ready = line.contains("step ") && line.contains("steps/s");
        seen.push(line);
        if ready {
            break;
        }
    }
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    // Drain stderr (the run may log more lines before it stops), then wait.
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(75), "{rest:?}");
    let all = rest.join("\n");
    assert!(all.contains("stopped by SIGTERM"), "{all}");
    let ck = polylbm::io::checkpoint::list_checkpoints(&d);
    let (step, path) = ck.last().expect("no checkpoint after SIGTERM");
    assert!(*step > 0);
    assert_eq!(dem_state(path).particles.len(), 36);
    let s = summary(&d);
    assert!(!s.ended_normally && s.steps == *step, "{s:?}");
    assert!(s.message.unwrap_or_default().contains("SIGTERM"));
}

#[test]
fn summary_of_a_coupled_run_names_every_stage_with_time_where_it_ran() {
    let d = scratch("dor-stages");
    let o = polylbm(
        &[
            "run",
            case("sedimentation_18_polygons.toml").to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
            "--set",
            "time.end=0.0025",
            "--set",
            "output.progress=\"off\"",
        ],
        1,
    );
    assert_ok(&o);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    let ranks = json["stage_seconds"].as_array().expect("stage_seconds");
    assert_eq!(ranks.len(), 1);
    for stage in polylbm::coupling::Stage::ALL {
        let name = stage.name();
        let s = ranks[0][name]
            .as_f64()
            .unwrap_or_else(|| panic!("stage {name} missing: {json}"));
        // Every stage runs in every coupled step (50 here): DEM, fields, forcing, sweep,
        // and the checks between steps.
        assert!(s > 0.0, "stage {name}: {s} s");
    }
}

/// Broke (would break): checkpoint format 3 stores the DEM state as typed datasets; a
/// DEM-only checkpoint of format 2 (JSON packed in a `u64` dataset, the fixture written by
/// the binary of 1e7d545 at t = 0.1 s of `cases/dem_pile.toml`) must still continue the
/// run. It reads into the same state as today's checkpoint of that step, contacts included,
/// and the run restarted from it ends in the same state as the uninterrupted one.
#[test]
fn format_2_dem_only_checkpoint_still_restarts_like_a_format_3_one() {
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/format2/dem_pile_step1000.h5");
    let full = scratch("dor-f2-full");
    run_mpi(1, &pile_args(full.to_str().unwrap(), 0.12, &[]));
    let ck = polylbm::io::checkpoint::list_checkpoints(&full);
    let at = |step: u64| {
        ck.iter()
            .find(|(s, _)| *s == step)
            .map(|(_, p)| p.clone())
            .unwrap_or_else(|| panic!("no checkpoint of step {step} in {ck:?}"))
    };
    let old = dem_state(&fixture);
    assert!(
        old.wall_history.iter().count() + old.pair_history.iter().count() > 0,
        "no contact in the fixture: the test would not exercise the contact histories"
    );
    let half = scratch("dor-f2-half");
    let hs = half.to_str().unwrap();
    // The uninterrupted run's own checkpoint at step 1000 (format 3), written through a
    // run of the first half.
    run_mpi(1, &pile_args(hs, 0.1, &[]));
    let now = dem_state(
        &polylbm::io::checkpoint::list_checkpoints(&half)
            .last()
            .unwrap()
            .1,
    );
    assert!(
        old == now,
        "the format-2 and format-3 states of step 1000 differ"
    );
    let again = scratch("dor-f2-again");
    let fx = fixture.to_str().unwrap();
    run_mpi(
        2,
        &pile_args(again.to_str().unwrap(), 0.12, &["--restart", fx]),
    );
    let end = dem_state(&at(1200));
    let restarted = polylbm::io::checkpoint::list_checkpoints(&again);
    let (step, path) = restarted.last().expect("a checkpoint at the end");
    assert_eq!(*step, 1200);
    assert!(
        dem_state(path) == end,
        "the run restarted from format 2 ends elsewhere"
    );
}
