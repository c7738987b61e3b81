//! The `polylbm` binary: `run`, `check`, `bench`, `info`. A thin layer over the library that
//! adds context to its typed errors and turns them into one-line messages and exit codes.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;

use polylbm::config::{self, Case, Derived};
use polylbm::coupling::{self, FluidSlab, Outcome, Restart, RunOptions, GIT_REV};
use polylbm::lbm::{macroscopic, Side, Sides};
use polylbm::parallel::{self, Decomposition};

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

/// A side as the case file spells it (`type = "…"`), with its lattice parameters.
fn side_name(s: &Side) -> String {
    match s {
        Side::Periodic => "periodic".into(),
        Side::Wall => "wall (half-way bounce-back)".into(),
        Side::MovingWall { u } => format!("moving_wall, u = ({:.4e}, {:.4e}) lattice", u[0], u[1]),
        Side::VelocityInlet {
            u,
            parabolic,
            ramp_steps,
        } => format!(
            "velocity_inlet, u = ({:.4e}, {:.4e}) lattice, profile {}{}",
            u[0],
            u[1],
            if *parabolic { "parabolic" } else { "uniform" },
            if *ramp_steps > 0.0 {
                format!(", ramped over {ramp_steps} steps")
            } else {
                String::new()
            }
        ),
        Side::PressureOutlet { rho } => format!("pressure_outlet, ρ = {rho:.6} lattice"),
    }
}

/// `", waveform …"` for a side's or the body force's waveform, empty without one.
fn wave_name(w: &Option<polylbm::lbm::driving::Waveform>) -> String {
    w.as_ref()
        .map(|w| format!(", waveform {}", w.describe()))
        .unwrap_or_default()
}

/// The body force's waveform and the absorbing layers (`polylbm check`, text and JSON).
fn report_driving(r: &mut CheckReport, case: &Case, d: &Derived) {
    if let Some(w) = &d.driving.body_force {
        r.line(
            "body force wave",
            format!(
                "g(t) = g{} (the collision of step n + 1 at t = n Δt)",
                wave_name(&Some(w.clone())).trim_start_matches(", waveform ")
            ),
        );
    }
    if !d.driving.is_steady() {
        r.set(
            "waveforms",
            serde_json::json!({
                "left": d.driving.sides[0],
                "right": d.driving.sides[1],
                "bottom": d.driving.sides[2],
                "top": d.driving.sides[3],
                "body_force": d.driving.body_force,
            }),
        );
    }
    if let (Some(spec), Some(sp)) = (&case.boundary.sponge, &d.sponge) {
        {
            let names: Vec<String> = spec.sides.iter().map(toml_name).collect();
            r.line(
                "sponge",
                format!(
                    "{} cells at {}, σ = {}·((W − d)/W)² per step (relaxing to each side's target equilibrium)",
                    sp.width,
                    names.join(", "),
                    sp.strength
                ),
            );
            r.set(
                "sponge",
                serde_json::json!({"width": sp.width, "strength": sp.strength, "sides": names}),
            );
        }
    } else if case.boundary.sponge.is_some() {
        r.line("sponge", "none (boundary.sponge.sides is empty)");
    }
}

/// A case-file enum value as the case file spells it (its serde name: `"trt"`,
/// `"two_point"`), not as Rust names it.
fn toml_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => "?".into(),
    }
}

/// What `polylbm check` says: aligned text lines, or one JSON object (`--json`), and the
/// warnings of both.
struct CheckReport {
    text: Vec<String>,
    json: serde_json::Map<String, serde_json::Value>,
    warnings: Vec<String>,
}

impl CheckReport {
    fn new() -> Self {
        Self {
            text: Vec::new(),
            json: serde_json::Map::new(),
            warnings: Vec::new(),
        }
    }
    /// A text line `label  text`.
    fn line(&mut self, label: &str, text: impl std::fmt::Display) {
        self.text.push(format!("{label:<15} {text}"));
    }
    /// A JSON field.
    fn set(&mut self, key: &str, v: impl Into<serde_json::Value>) {
        self.json.insert(key.into(), v.into());
    }
    fn warn(&mut self, w: String) {
        self.warnings.push(w);
    }
    /// Print it (on rank 0 only); `error` is the reason `check` fails, if it does.
    fn print(mut self, json: bool, error: Option<&str>) {
        if json {
            self.set("warnings", self.warnings.clone());
            self.set("ok", error.is_none());
            if let Some(e) = error {
                self.set("error", e);
            }
            match serde_json::to_string_pretty(&serde_json::Value::Object(self.json)) {
                Ok(t) => println!("{t}"),
                Err(e) => eprintln!("error: --json: {e}"),
            }
        } else {
            for l in &self.text {
                println!("{l}");
            }
            for w in &self.warnings {
                println!("{:<15} {w}", "warning");
            }
        }
    }
}

/// Steps × cells above which `check` warns that the run is very long: 10¹³ lattice
/// updates, ≈ 28 h at 100 MLUPS (about one core near the memory bandwidth of this kind of
/// machine, `polylbm bench`).
const ABSURD_UPDATES: f64 = 1e13;

/// τ below which `check` warns: at τ − ½ < 0.01 BGK is at its stability edge and Δt ∝ τ − ½
/// makes the step count explode (τ = 0.5001 needs 10⁸ steps for what τ = 0.51 does in 10⁶).
const TAU_WARN: f64 = 0.51;

fn cmd_check(
    world: &SimpleCommunicator,
    path: Option<&PathBuf>,
    set: &[String],
    json: bool,
) -> Result<()> {
    let case = load_case(path, set)?;
    // The same estimate and refusal as `run`, before anything is built (an error: exit 1).
    let lattice = case
        .fluid
        .enabled
        .then(|| Derived::new(&case))
        .transpose()?;
    let mem = coupling::memory::check(world, &case, lattice.as_ref())?;
    let particles = if case.particles.is_empty() {
        None
    } else {
        Some(coupling::particles::build_world(&case)?)
    };
    let mut r = CheckReport::new();
    r.set("case", case.name.clone());
    if !case.fluid.enabled {
        let dt = case.time.dt.unwrap_or_default();
        let steps = coupling::outputs::dem_only_steps(case.time.end, dt);
        r.line(
            "case",
            format!("{} (DEM only: fluid.enabled = false)", case.name),
        );
        r.line(
            "domain",
            format!("{} × {} m", case.domain.lx, case.domain.ly),
        );
        r.line("memory", mem.describe());
        r.line(
            "outer step",
            format!("Δt = {dt:.6e} s, {steps} steps to t = {} s", case.time.end),
        );
        r.set("fluid", false);
        r.set("dt", dt);
        r.set("steps", steps);
        if let Some(w) = &particles {
            report_dem(&mut r, w, dt);
        }
        if world.rank() == 0 {
            r.print(json, None);
        }
        return Ok(());
    }
    let d = lattice.expect("the fluid is on");
    let Sides {
        left,
        right,
        bottom,
        top,
    } = &d.sides;
    r.line("case", &case.name);
    r.line(
        "lattice",
        format!("{} × {} = {} cells, h = {:.6e} m", d.nx, d.ny, d.cells, d.h),
    );
    r.line(
        "time step",
        format!(
            "Δt = {:.6e} s, {} steps to t = {} s",
            d.dt, d.steps, case.time.end
        ),
    );
    let collision = toml_name(&d.collision);
    r.line(
        "relaxation",
        format!(
            "τ = {}, ν_lattice = {:.6}, collision {collision}",
            d.tau, d.nu_lattice
        ),
    );
    r.line(
        "lattice speed",
        format!(
            "h/Δt = {:.6e} m/s (c_s = {:.6e} m/s)",
            d.c,
            d.c / 3f64.sqrt()
        ),
    );
    r.line(
        "body force",
        format!(
            "({:.6e}, {:.6e}) lattice units",
            d.body_force[0], d.body_force[1]
        ),
    );
    for (k, v) in [
        ("nx", serde_json::Value::from(d.nx)),
        ("ny", d.ny.into()),
        ("cells", d.cells.into()),
        ("h", d.h.into()),
        ("dt", d.dt.into()),
        ("steps", d.steps.into()),
        ("tau", d.tau.into()),
        ("nu_lattice", d.nu_lattice.into()),
        ("collision", collision.clone().into()),
        ("lattice_speed", d.c.into()),
        (
            "body_force_lattice",
            vec![d.body_force[0], d.body_force[1]].into(),
        ),
        ("memory_bytes", d.memory_bytes.into()),
        ("streaming", toml_name(&d.streaming).into()),
        ("storage", toml_name(&d.storage).into()),
        ("mach_limit", case.limits.mach.into()),
    ] {
        r.set(k, v);
    }
    // The largest speed: what the case sets (walls, inlet, initial field), what the body
    // force implies, and what the particles reach (their initial speed, their settling).
    r.line(
        "max velocity",
        format!(
            "{:.6e} m/s from {} (set or implied by the case)",
            d.u_max.0, d.u_max.1
        ),
    );
    if let Some(w) = &particles {
        use coupling::particles::settling::settling_estimate;
        match settling_estimate(w, case.fluid.rho, case.fluid.nu, case.time.end) {
            Some(s) => {
                r.line(
                    "settling",
                    format!(
                        "{:.4e} m/s (particle {} falling alone, Re_p = {:.4}: equal-area disk, cylinder drag law, free fall until time.end)",
                        s.speed, s.id, s.reynolds
                    ),
                );
                r.set("settling_speed", s.speed);
                r.set("settling_reynolds", s.reynolds);
                r.set("settling_particle", s.id);
            }
            None => r.line("settling", "none (no buoyant weight)"),
        }
    }
    let u_max = coupling::particles::settling::speed_estimate(&case, &d, particles.as_ref());
    let mach = d.vel(u_max.0) * 3f64.sqrt();
    let reynolds = u_max.0 * case.domain.lx.min(case.domain.ly) / case.fluid.nu;
    r.line(
        "Mach",
        format!(
            "{mach:.4} from {}; limits.mach = {}",
            u_max.1, case.limits.mach
        ),
    );
    r.line(
        "Reynolds",
        format!(
            "{reynolds:.4} ({:.4e} m/s, the narrower side as length)",
            u_max.0
        ),
    );
    r.set("u_max", u_max.0);
    r.set("u_max_from", u_max.1);
    r.set("mach", mach);
    r.set("reynolds", reynolds);
    r.line("memory", mem.describe());
    let mib = |b: u64| (b * d.cells) as f64 / 1048576.0;
    r.line(
        "populations",
        format!(
            "{:.1} MiB for the populations, fluid.streaming = {}, fluid.storage = {} (f64: two_lattice {:.1} MiB, in_place {:.1} MiB; f32: two_lattice {:.1} MiB, in_place {:.1} MiB)",
            d.memory_bytes as f64 / 1048576.0,
            toml_name(&d.streaming),
            toml_name(&d.storage),
            mib(144),
            mib(72),
            mib(72),
            mib(36)
        ),
    );
    let waves = &d.driving.sides;
    r.line(
        "sides",
        format!("left: {}{}", side_name(left), wave_name(&waves[0])),
    );
    r.line(
        "",
        format!("right: {}{}", side_name(right), wave_name(&waves[1])),
    );
    r.line(
        "",
        format!("bottom: {}{}", side_name(bottom), wave_name(&waves[2])),
    );
    r.line(
        "",
        format!("top: {}{}", side_name(top), wave_name(&waves[3])),
    );
    report_driving(&mut r, &case, &d);
    let b = &case.boundary;
    r.set(
        "sides",
        serde_json::to_value([&b.left, &b.right, &b.bottom, &b.top])
            .map(|v| serde_json::json!({"left": v[0], "right": v[1], "bottom": v[2], "top": v[3]}))
            .unwrap_or_default(),
    );
    match d.output_every {
        Some(k) => r.line(
            "output",
            format!("every {k} steps, to {}", case.output_dir().display()),
        ),
        None => r.line(
            "output",
            format!("last step only, to {}", case.output_dir().display()),
        ),
    }
    r.set("output_dir", case.output_dir().display().to_string());
    if d.tau < TAU_WARN {
        r.warn(format!(
            "fluid.tau = {} is below {TAU_WARN}: BGK is at its stability edge and Δt ∝ τ − ½ \
             makes {} steps",
            d.tau, d.steps
        ));
    }
    let updates = d.steps as f64 * d.cells as f64;
    if updates > ABSURD_UPDATES {
        r.warn(format!(
            "{} steps × {} cells = {updates:.2e} lattice updates: ≈ {:.0} core-hours at 100 MLUPS",
            d.steps,
            d.cells,
            updates / 1e8 / 3600.0
        ));
    }
    if let Some(w) = &particles {
        report_dem(&mut r, w, d.dt);
        r.line(
            "ibm",
            format!(
                "kernel {}, {}, internal-fluid term {}, virtual mass C_v = {}, markers retracted {} h",
                toml_name(&case.ibm.kernel),
                ibm_forcing_text(&case.ibm),
                if case.ibm.internal_fluid { "on" } else { "off" },
                case.ibm.virtual_mass,
                case.ibm.retraction
            ),
        );
        r.set("ibm_kernel", toml_name(&case.ibm.kernel));
        r.set("ibm_solver", toml_name(&case.ibm.solver));
    }
    let error = (mach > case.limits.mach).then(|| {
        format!(
            "estimated Mach number {mach:.4} from {} ({:.4e} m/s) exceeds limits.mach = {} \
             (refine domain.h, lower fluid.tau, or raise limits.mach deliberately)",
            u_max.1, u_max.0, case.limits.mach
        )
    });
    if world.rank() == 0 {
        r.print(json, error.as_deref());
    }
    match error {
        Some(e) => Err(anyhow::anyhow!(e)),
        None => Ok(()),
    }
}

/// The particle count and the DEM time-step estimate (2D: per unit depth).
fn report_dem(r: &mut CheckReport, w: &polylbm::dem::DemWorld, dt_outer: f64) {
    let ps = w.store().as_slice();
    let mass: f64 = ps.iter().map(|p| p.mass).sum();
    r.line(
        "particles",
        format!("{} (total mass {mass:.6e} kg per m of depth)", ps.len()),
    );
    r.set("particles", ps.len());
    match w.time_step_estimate() {
        Some(e) => {
            let n_sub = w.n_sub_for(dt_outer);
            r.line(
                "DEM time step",
                format!(
                    "critical {:.4e} s (particle {}), used ≤ {:.4e} s → n_sub = {n_sub} per outer step",
                    e.dt_crit, e.critical_id, e.dt_max
                ),
            );
            r.set("dem_dt_critical", e.dt_crit);
            r.set("n_sub", n_sub);
        }
        None => {
            r.line("DEM time step", "no mobile particle: n_sub = 1");
            r.set("n_sub", 1);
        }
    }
}

fn cmd_bench(
    world: &SimpleCommunicator,
    nx: usize,
    ny: usize,
    steps: u64,
    reps: usize,
    set: &[String],
) -> Result<()> {
    let size = world.size() as usize;
    anyhow::ensure!(
        nx >= 2 && ny >= size,
        "bench: need nx ≥ 2 and ny ≥ ranks ({size})"
    );
    let text = format!(
        "name = \"bench\"\n[domain]\nlx = {nx}.0\nly = {ny}.0\nh = 1.0\n[fluid]\nnu = 0.1\ntau = 0.8\n\
         [boundary]\nleft = {{ type = \"periodic\" }}\nright = {{ type = \"periodic\" }}\n\
         bottom = {{ type = \"periodic\" }}\ntop = {{ type = \"periodic\" }}\n[time]\nend = 1.0\n"
    );
    let case = config::load_str(&text, "<bench>", set)?;
    let d = Derived::new(&case)?;
    if world.rank() == 0 {
        println!(
            "streaming {}, storage {}: {:.1} MiB of populations ({} B per cell)",
            toml_name(&d.streaming),
            toml_name(&d.storage),
            d.memory_bytes as f64 / 1048576.0,
            d.memory_bytes / d.cells.max(1)
        );
    }
    let decomp = Decomposition::new(ny, size, world.rank() as usize, true);
    let mut slab = FluidSlab::new(&d, &decomp, case.fluid.magic);
    let k = 2.0 * std::f64::consts::PI / ny as f64;
    macroscopic::initialise(&mut slab.pops, decomp.y0, |_, y| {
        (1.0, 0.01 * (k * y).sin(), 0.0)
    });
    slab.invalidate_halo();
    // Warm-up, and the step count for about 1.5 s per repetition.
    let t = Instant::now();
    let mut warm = 0u64;
    while warm < 2 || t.elapsed().as_secs_f64() < 0.3 {
        slab.step(world, &decomp);
        warm += 1;
        let stop = parallel::any(world, warm >= 2 && t.elapsed().as_secs_f64() >= 0.3);
        if stop {
            break;
        }
    }
    let per = parallel::max_f64(world, t.elapsed().as_secs_f64() / warm as f64);
    let steps = if steps > 0 {
        steps
    } else {
        ((1.5 / per) as u64).max(4)
    };
    let mut best = f64::INFINITY;
    for r in 0..reps.max(1) {
        world.barrier();
        let t = Instant::now();
        for _ in 0..steps {
            slab.step(world, &decomp);
        }
        world.barrier();
        let el = parallel::max_f64(world, t.elapsed().as_secs_f64());
        best = best.min(el);
        if world.rank() == 0 {
            println!(
                "rep {r}: {steps} steps in {el:.4} s = {:.1} MLUPS",
                (nx * ny) as f64 * steps as f64 / el / 1e6
            );
        }
    }
    let mlups = (nx * ny) as f64 * steps as f64 / best / 1e6;
    if world.rank() == 0 {
        println!(
            "MLUPS={mlups:.1} ranks={size} threads={} nx={nx} ny={ny}",
            rayon::current_num_threads()
        );
    }
    Ok(())
}

/// `bench --case`: the case's lattice with its fluid alone and with its particles, the
/// same number of steps, alternating; prints both and their ratio, and the usual last line
/// for the coupled run. Runs in a scratch directory that is removed afterwards. With
/// `restart`, the coupled runs continue from that checkpoint for `steps` steps (a phase of
/// the run later than its start, e.g. a resting pile whose DEM sub-cycles dominate).
fn cmd_bench_case(
    world: &SimpleCommunicator,
    path: &std::path::Path,
    set: &[String],
    restart: Option<&std::path::Path>,
    steps: u64,
    reps: usize,
) -> Result<()> {
    let mut case = config::load_file(path, set)?;
    let d = Derived::new(&case)?;
    let steps = if steps > 0 { steps } else { 200 };
    // The checkpoint's step (its lattice and particles are checked by the run itself).
    let start = match restart {
        Some(p) => {
            let (meta, _) = polylbm::io::checkpoint::open_checkpoint(world, p)
                .with_context(|| format!("bench --restart {}", p.display()))?;
            if world.rank() == 0 {
                println!(
                    "coupled runs continue from {} (step {}, t = {:.6e} s)",
                    p.display(),
                    meta.step,
                    meta.time
                );
            }
            meta.step
        }
        None => 0,
    };
    case.time.end = (start + steps) as f64 * d.dt;
    case.time.dt = None;
    case.output.fields = false;
    case.output.png_interval = 0.0;
    case.output.progress = config::Progress::Off;
    case.checkpoint.interval = 0.0;
    case.checkpoint.wall_interval = 0.0;
    case.checkpoint.at_end = false;
    anyhow::ensure!(
        !case.particles.is_empty(),
        "bench --case: {} has no particles",
        path.display()
    );
    let mut fluid = case.clone();
    fluid.particles.clear();
    fluid.dem = None;
    fluid.time.end = steps as f64 * d.dt;
    let tmp = std::env::temp_dir().join(format!("polylbm-bench-{}", std::process::id()));
    // Scratch runs, one after another into the same directory.
    let fluid_opts = RunOptions {
        out: Some(tmp.clone()),
        overwrite: true,
        ..Default::default()
    };
    let opts = RunOptions {
        out: Some(tmp.clone()),
        restart: restart.map(|p| coupling::Restart::File(p.to_path_buf())),
        overwrite: true,
        restart_changed: false,
    };
    let (mut best_f, mut best_p) = (0.0f64, 0.0f64);
    for r in 0..reps.max(1) {
        let alone = coupling::run(world, &fluid, &fluid_opts)?;
        let f = alone.mlups;
        let coupled = coupling::run(world, &case, &opts)?;
        let p = coupled.mlups;
        best_f = best_f.max(f);
        best_p = best_p.max(p);
        if world.rank() == 0 {
            println!(
                "rep {r}: fluid only {f:.2} MLUPS, with {} particles {p:.2} MLUPS",
                case.particles.len()
            );
            // Where each step's time went, ms per step on each rank: the fluid alone
            // (its sweep includes the halo), then with the particles.
            for (what, run) in [("fluid only", &alone), ("coupled", &coupled)] {
                for (rank, st) in run.stage_seconds.iter().enumerate() {
                    let parts: Vec<String> = st
                        .named()
                        .iter()
                        .map(|(name, s)| format!("{name} {:.3}", s * 1e3 / steps as f64))
                        .collect();
                    println!("  {what}, rank {rank} ms/step: {}", parts.join(", "));
                }
            }
        }
    }
    world.barrier();
    if world.rank() == 0 {
        let _ = std::fs::remove_dir_all(&tmp);
        println!(
            "fluid-only MLUPS={best_f:.2} coupled MLUPS={best_p:.2} ratio={:.3} ({} steps, best of {})",
            best_p / best_f,
            steps,
            reps.max(1)
        );
        println!(
            "MLUPS={best_p:.1} ranks={} threads={} nx={} ny={}",
            world.size(),
            rayon::current_num_threads(),
            d.nx,
            d.ny
        );
    }
    Ok(())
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

/// How `check` describes the forcing of `[ibm]`: fixed passes, passes to a residual, or the
/// implicit solve.
fn ibm_forcing_text(ibm: &polylbm::config::Ibm) -> String {
    let tol = ibm.slip_tolerance;
    match (ibm.solver, tol > 0.0) {
        (polylbm::config::IbmSolver::Implicit, _) => format!(
            "implicit marker forces (conjugate gradients) to a slip below {tol:e} m/s, at most {} products",
            ibm.iterations
        ),
        (_, true) => format!(
            "multi-direct forcing to a slip below {tol:e} m/s, at most {} passes",
            ibm.iterations
        ),
        (_, false) => format!("{} iteration(s)", ibm.iterations),
    }
}
