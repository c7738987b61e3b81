//! The `polylbm` binary: `run`, `check`, `bench`, `info`. A thin layer over the library that
//! adds context to its typed errors and turns them into one-line messages and exit codes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use mpi::topology::{Communicator, SimpleCommunicator};

use polylbm::config::{self, Case, Derived};
use polylbm::coupling::{self, Outcome, Restart, RunOptions, GIT_REV};

mod cli;
use cli::bench::{cmd_bench, cmd_bench_case};
use cli::check::cmd_check;

/// The embedded default case (`cases/default.toml`).
const DEFAULT_CASE: &str = include_str!("../cases/default.toml");

#[derive(Parser)]
#[command(
    name = "polylbm",
    version,
    about = "Polygonal DEM + lattice Boltzmann + immersed boundary, MPI-parallel",
    after_help = "Logging: to stderr, each line stamped with the wall time since start. The level is \
info by default; -v, -q, --log-level, or the environment variable POLYLBM_LOG (a tracing filter, \
e.g. POLYLBM_LOG=debug) change it, the flags first. Colours only when stderr is a terminal \
(and NO_COLOR is unset)."
)]
struct Cli {
    /// Worker threads per rank (default: RAYON_NUM_THREADS or all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// More log output: -v debug, -vv trace.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Less log output: -q warnings and errors only, -qq errors only.
    #[arg(short, long, action = clap::ArgAction::Count, global = true, conflicts_with = "verbose")]
    quiet: u8,
    /// Log level (error, warn, info, debug, trace) or a tracing filter such as
    /// "polylbm=debug"; overrides -v, -q and POLYLBM_LOG.
    #[arg(long, global = true, value_name = "LEVEL")]
    log_level: Option<String>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a case (the embedded default case when CASE is omitted): fluid only, fluid with
    /// particles, or particles only (fluid.enabled = false). SIGTERM or SIGINT ends the step,
    /// writes a checkpoint and exits with status 75; continue with --restart latest.
    Run {
        /// Case file (TOML).
        case: Option<PathBuf>,
        /// Output directory (overrides output.dir).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a case key, e.g. --set time.end=0.5 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Continue from a checkpoint file, or `latest` for the newest in the output directory
        /// (any rank count; the results are those of an uninterrupted run, bit for bit).
        #[arg(long, value_name = "FILE|latest")]
        restart: Option<String>,
        /// Start a new run in an output directory that holds another run's outputs: its
        /// same-named files are written over, nothing else is removed.
        #[arg(long, conflicts_with = "restart")]
        overwrite: bool,
        /// With --restart: continue although the case's physics parameters (fluid.tau,
        /// the sides, the particles…) differ from the checkpoint's.
        #[arg(long, requires = "restart")]
        restart_changed: bool,
    },
    /// Validate a case and print the derived lattice parameters, the estimated Mach and
    /// Reynolds numbers (from the largest of the set velocities, the body force and the
    /// particles' settling speed) and warnings. Fails (exit 1) when the estimated Mach number
    /// exceeds limits.mach.
    Check {
        /// Case file (TOML); the embedded default when omitted.
        case: Option<PathBuf>,
        /// Override a case key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the derived parameters as one JSON object (TOML spellings of the options).
        #[arg(long)]
        json: bool,
    },
    /// Time the pure fluid kernel (periodic, BGK; f64 storage unless --set
    /// fluid.storage=\"f32\"); with --case, time a case with and
    /// without its particles on the same lattice (IBM + DEM overhead), with the wall time
    /// per stage of the step on every rank.
    Bench {
        /// A case to time: its fluid alone, then with its particles, `--steps` steps each
        /// (default 200), `--reps` alternating pairs (best of each); no output is kept.
        #[arg(long, value_name = "CASE")]
        case: Option<PathBuf>,
        /// Override a key of --case, or of the fluid kernel's case without it (e.g.
        /// `fluid.streaming=in_place`, `fluid.storage=\"f32\"`; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// With --case: the coupled runs continue from this checkpoint of the case (e.g. a
        /// resting pile) for `--steps` steps; the fluid-only runs start from rest (their
        /// cost does not depend on the flow).
        #[arg(long, value_name = "CHECKPOINT", requires = "case")]
        restart: Option<PathBuf>,
        /// Cells along x (the fluid kernel; ignored with --case).
        #[arg(long, default_value_t = 4000)]
        nx: usize,
        /// Cells along y (the fluid kernel; ignored with --case).
        #[arg(long, default_value_t = 4000)]
        ny: usize,
        /// Steps per repetition (0: about 1.5 s worth; with --case, 200).
        #[arg(long, default_value_t = 0)]
        steps: u64,
        /// Repetitions; the best is reported (with --case, of the fluid and coupled runs each).
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
    /// Print build and runtime information.
    Info,
}

/// The log filter: `--log-level`, else -v/-q, else `POLYLBM_LOG`, else info.
fn log_filter(cli: &Cli) -> Result<tracing_subscriber::EnvFilter, String> {
    use tracing_subscriber::EnvFilter;
    if let Some(l) = &cli.log_level {
        return EnvFilter::try_new(l).map_err(|e| format!("--log-level {l:?}: {e}"));
    }
    let level = match (cli.verbose, cli.quiet) {
        (0, 0) => None,
        (1, _) => Some("debug"),
        (v, _) if v >= 2 => Some("trace"),
        (_, 1) => Some("warn"),
        _ => Some("error"),
    };
    if let Some(l) = level {
        return Ok(EnvFilter::new(l));
    }
    match std::env::var("POLYLBM_LOG") {
        Ok(v) => EnvFilter::try_new(&v).map_err(|e| format!("POLYLBM_LOG={v:?}: {e}")),
        Err(_) => Ok(EnvFilter::new("info")),
    }
}

fn load_case(path: Option<&PathBuf>, set: &[String]) -> Result<Case, config::ConfigError> {
    match path {
        Some(p) => config::load_file(p, set),
        None => config::load_str(DEFAULT_CASE, "<embedded default case>", set),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let filter = match log_filter(&cli) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Colour codes only on a terminal: a redirected log (a Slurm .out file) stays plain text.
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    if matches!(cli.cmd, Cmd::Run { .. }) {
        // Before MPI and the set-up: a SIGTERM that arrives early still stops the run
        // after its first step with a checkpoint (instead of killing it with nothing saved).
        coupling::signals::Signals::install();
    }
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(ansi)
        .with_timer(tracing_subscriber::fmt::time::uptime())
        .init();
    // The main thread is worker 0 of the rayon pool: a parallel loop started from it runs
    // on it (and the others steal), instead of being injected into a pool of other threads
    // and waited for — that hand-over cost a futex wake-up per loop: the coupled 18-polygon
    // step ran at 0.27–0.33 of the fluid-only MLUPS without this, 0.53–0.55 with it (paired
    // runs, 1 thread). MPI calls stay on this thread, outside parallel loops.
    let threads = cli.threads.unwrap_or(0); // 0: RAYON_NUM_THREADS or the core count
    if let Err(e) = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .use_current_thread()
        .build_global()
    {
        eprintln!("error: --threads {threads}: {e}");
        return ExitCode::from(2);
    }
    // MPI calls stay on the main thread; rayon threads never call MPI.
    let Some((universe, _)) = mpi::initialize_with_threading(mpi::Threading::Funneled) else {
        eprintln!("error: MPI could not be initialised");
        return ExitCode::from(3);
    };
    let world = universe.world();
    let result = match &cli.cmd {
        Cmd::Run {
            case,
            out,
            set,
            restart,
            overwrite,
            restart_changed,
        } => {
            let flags = (*overwrite, *restart_changed);
            cmd_run(
                &world,
                case.as_ref(),
                out.clone(),
                set,
                restart.as_deref(),
                flags,
            )
        }
        Cmd::Check { case, set, json } => cmd_check(&world, case.as_ref(), set, *json).map(|()| 0),
        Cmd::Bench {
            case: Some(path),
            set,
            restart,
            steps,
            reps,
            ..
        } => cmd_bench_case(&world, path, set, restart.as_deref(), *steps, *reps).map(|()| 0),
        Cmd::Bench {
            case: None,
            set,
            nx,
            ny,
            steps,
            reps,
            ..
        } => cmd_bench(&world, *nx, *ny, *steps, *reps, set).map(|()| 0),
        Cmd::Info => cmd_info(&world).map(|()| 0),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            // One line: the chain of contexts joined, skipping a cause whose text its
            // parent already ends with (errors that print their source and also return
            // it, like the HDF5 ones, said it twice).
            let mut msg: Vec<String> = Vec::new();
            for c in e.chain() {
                let t = c.to_string();
                if !msg.last().is_some_and(|m| m.ends_with(&t)) {
                    msg.push(t);
                }
            }
            let on_rank = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<polylbm::coupling::RunError>(),
                    Some(polylbm::coupling::RunError::OnRank { .. })
                )
            });
            if on_rank && world.size() > 1 {
                // Only this rank may have failed; the others would wait for its next
                // message for ever (a hung job holds its allocation until the wall-time
                // limit). Files already written stay intact (atomic writes).
                eprintln!("error: {}", msg.join(": "));
                use std::io::Write;
                let _ = std::io::stderr().flush();
                world.abort(1);
            }
            if world.rank() == 0 {
                eprintln!("error: {}", msg.join(": "));
            }
            ExitCode::FAILURE
        }
    }
}

/// Exit status of a run stopped by SIGTERM/SIGINT after writing its checkpoint
/// (EX_TEMPFAIL: "try again", e.g. resubmit with --restart latest).
const EXIT_INTERRUPTED: u8 = 75;

fn cmd_run(
    world: &SimpleCommunicator,
    path: Option<&PathBuf>,
    out: Option<PathBuf>,
    set: &[String],
    restart: Option<&str>,
    (overwrite, restart_changed): (bool, bool),
) -> Result<u8> {
    let case = load_case(path, set)?;
    let rank0 = world.rank() == 0;
    if rank0 && case.fluid.enabled {
        let d = Derived::new(&case)?;
        // The Mach and Reynolds numbers of the largest speed `check` expects, particle
        // settling included (the lattice's own d.mach sees only the speeds the case sets).
        let (u, from) = coupling::particles::settling::case_speed_estimate(&case, &d);
        tracing::info!(
            "case {}: {} × {} cells, h = {:.4e} m, Δt = {:.4e} s, {} steps, Mach ≈ {:.3}, Re ≈ {:.4} (from {from}); {} ranks × {} threads",
            case.name,
            d.nx,
            d.ny,
            d.h,
            d.dt,
            d.steps,
            d.vel(u) * 3f64.sqrt(),
            u * case.domain.lx.min(case.domain.ly) / case.fluid.nu,
            world.size(),
            rayon::current_num_threads()
        );
    }
    let restart = restart.map(|r| match r {
        "latest" => Restart::Latest,
        f => Restart::File(PathBuf::from(f)),
    });
    let report = coupling::run(
        world,
        &case,
        &RunOptions {
            out,
            restart,
            overwrite,
            restart_changed,
        },
    )
    .with_context(|| format!("case {}", case.name))?;
    if let Outcome::Interrupted { signal, checkpoint } = &report.outcome {
        if rank0 {
            let written = match checkpoint {
                Some(c) => format!("checkpoint {}", c.display()),
                None => "no checkpoint".into(),
            };
            eprintln!(
                "stopped by {signal} at step {}; {written}; continue with: polylbm run <case> --restart latest",
                report.steps
            );
        }
        return Ok(EXIT_INTERRUPTED);
    }
    if rank0 {
        tracing::info!(
            "done: {} steps in {:.2} s, {:.1} MLUPS, mass drift {:.2e}; output in {}",
            report.steps,
            report.wall,
            report.mlups,
            report.mass_drift,
            report.dir.display()
        );
    }
    Ok(0)
}

fn cmd_info(world: &SimpleCommunicator) -> Result<()> {
    if world.rank() == 0 {
        println!("polylbm {} (git {GIT_REV})", env!("CARGO_PKG_VERSION"));
        println!(
            "MPI: {}",
            mpi::environment::library_version()
                .unwrap_or_default()
                .trim()
        );
        println!(
            "ranks: {}, threads per rank: {}",
            world.size(),
            rayon::current_num_threads()
        );
        println!("HDF5: {:?}", hdf5::library_version());
    }
    Ok(())
}
