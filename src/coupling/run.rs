//! A whole run: set-up, the time loop with output cadence, guards and progress, and the
//! final outputs (`fields_<step>.h5`, `fields.xdmf`, `summary.json`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;

use super::FluidSlab;
use crate::config::{Case, Derived, Initial, Progress};
use crate::io::{self, FieldOutput, FieldSnapshot, ParticlePolygons, RunSummary, StageSeconds};
use crate::lbm::{macroscopic, Fields, RowSpans};
use crate::parallel::{self, Decomposition};

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The case's derived parameters are impossible.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// Output could not be written.
    #[error(transparent)]
    Io(#[from] io::IoError),
    /// The fluid blew up; the fields at that step were written for inspection.
    #[error("step {step} (t = {time:.6e} s): {what} at cell ({x}, {y}) = ({px:.4e}, {py:.4e}) m; {hint}")]
    Blowup {
        /// Step at which the guard fired.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// What was found.
        what: String,
        /// Global cell x.
        x: usize,
        /// Global cell y.
        y: usize,
        /// Position x (m).
        px: f64,
        /// Position y (m).
        py: f64,
        /// Likely cause.
        hint: String,
    },
    /// Particle set-up or coupling failed.
    #[error(transparent)]
    Particles(#[from] super::particles::ParticleError),
    /// A checkpoint does not fit the case.
    #[error("cannot restart from {path}: {reason}")]
    Restart {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A particle guard fired: a particle left the domain or two overlap too much.
    #[error("step {step} (t = {time:.6e} s): {what}; {hint}")]
    ParticleGuard {
        /// Step at which the guard fired.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// What was found, naming the particle(s).
        what: String,
        /// Likely cause.
        hint: String,
    },
    /// A step failed on this rank, possibly on this rank alone (a particle beyond the reach
    /// of the rows swept early, a non-finite DEM state, rank 0 unable to append to
    /// `particles.csv`): the other ranks may be waiting for this one's next message, so
    /// the binary reports the error from this rank and aborts the job (see `main`)
    /// instead of leaving them hung.
    #[error("step {step} (t = {time:.6e} s), rank {rank}: {err}")]
    OnRank {
        /// Step that failed.
        step: u64,
        /// Simulated time (s) at the end of that step.
        time: f64,
        /// The rank that failed.
        rank: usize,
        /// What failed.
        err: Box<RunError>,
    },
    /// More ranks than rows.
    #[error("{ranks} ranks but only {rows} lattice rows: use at most {rows} ranks")]
    TooManyRanks {
        /// Ranks.
        ranks: usize,
        /// Rows.
        rows: usize,
    },
}

/// How many of `available` rows a pool thread should sweep beside the next step's work of
/// the same kind: it swept `rows` in `sweep_s` s beside `work_s` s of work this step, so
/// as many as it sweeps in `work_s`, less 10 % (half of them when nothing was measured).
fn beside_share(rows: usize, sweep_s: f64, work_s: f64, available: usize) -> usize {
    if rows > 0 && sweep_s > 0.0 {
        ((rows as f64 / sweep_s * work_s * 0.9) as usize).min(available)
    } else {
        available / 2
    }
}

/// `err` of `step` on `rank` as [`RunError::OnRank`].
fn on_rank(step: u64, dt: f64, rank: usize, err: RunError) -> RunError {
    RunError::OnRank {
        step,
        time: step as f64 * dt,
        rank,
        err: Box::new(err),
    }
}

/// Where to restart from.
#[derive(Clone, Debug, PartialEq)]
pub enum Restart {
    /// The newest `checkpoint_<step>.h5` in the output directory.
    Latest,
    /// A given checkpoint file.
    File(PathBuf),
}

/// What the caller chose on the command line.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output directory overriding the case's.
    pub out: Option<PathBuf>,
    /// Continue from a checkpoint.
    pub restart: Option<Restart>,
}

/// How a run ended without error.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Reached `time.end`.
    Completed,
    /// Stopped by a signal after writing a checkpoint.
    Interrupted {
        /// SIGTERM or SIGINT.
        signal: String,
        /// The checkpoint written (none for cases with particles).
        checkpoint: Option<PathBuf>,
    },
}

/// The result of a completed run (rank 0's view).
#[derive(Clone, Debug)]
pub struct RunReport {
    /// Steps done.
    pub steps: u64,
    /// Wall time of the time loop (s).
    pub wall: f64,
    /// Million lattice updates per second.
    pub mlups: f64,
    /// Relative mass drift.
    pub mass_drift: f64,
    /// Wall time per stage, one entry per rank (empty for DEM-only runs).
    pub stage_seconds: Vec<StageSeconds>,
    /// Output directory.
    pub dir: PathBuf,
    /// Completed or interrupted.
    pub outcome: Outcome,
}

/// The git revision compiled in.
pub const GIT_REV: &str = env!("POLYLBM_GIT_REV");

struct Progressor {
    bar: Option<indicatif::ProgressBar>,
    log_every: f64,
    last_log: Instant,
    start: Instant,
    total: u64,
    cells: f64,
}

impl Progressor {
    fn new(rank0: bool, mode: Progress, total: u64, cells: f64, log_every: f64) -> Self {
        let tty = std::io::stderr().is_terminal();
        let show_bar = rank0 && (mode == Progress::Bar || (mode == Progress::Auto && tty));
        let bar = show_bar.then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} steps  {per_sec}  {msg}  ETA {eta}",
                )
                .expect("static template"),
            );
            b
        });
        let log = rank0 && bar.is_none() && mode != Progress::Off;
        Self {
            bar,
            log_every: if log { log_every } else { f64::INFINITY },
            last_log: Instant::now(),
            start: Instant::now(),
            total,
            cells,
        }
    }

    fn update(&mut self, step: u64, done_in_run: u64, time: f64) {
        let el = self.start.elapsed().as_secs_f64().max(1e-9);
        let mlups = self.cells * done_in_run as f64 / el / 1e6;
        if let Some(b) = &self.bar {
            b.set_position(step);
            if step % 16 == 0 {
                b.set_message(format!("{mlups:.1} MLUPS  t = {time:.4e} s"));
            }
        } else if self.last_log.elapsed().as_secs_f64() >= self.log_every {
            self.last_log = Instant::now();
            let rate = done_in_run as f64 / el;
            let eta = (self.total.saturating_sub(step)) as f64 / rate.max(1e-9);
            tracing::info!(
                "step {step}/{} ({:.0} %), t = {time:.4e} s, {rate:.1} steps/s, {mlups:.1} MLUPS, ETA {eta:.0} s",
                self.total,
                100.0 * step as f64 / self.total as f64
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Global density and velocity in physical units for output, from lattice fields.
fn physical(fields: &Fields, rho_f: f64, c: f64) -> (Vec<f64>, Vec<f64>) {
    let rho: Vec<f64> = fields.rho.iter().map(|r| r * rho_f).collect();
    let mut u = Vec::with_capacity(2 * fields.ux.len());
    for (ux, uy) in fields.ux.iter().zip(&fields.uy) {
        u.push(ux * c);
        u.push(uy * c);
    }
    (rho, u)
}

/// Worst cell of this slab: (badness, x, y, is_nan); badness = Mach, or ∞ for NaN.
fn worst_cell(fields: &Fields, nx: usize, y0: usize) -> (f64, usize, usize, bool) {
    let mut worst = (0.0, 0, y0, false);
    for (k, ((r, ux), uy)) in fields
        .rho
        .iter()
        .zip(&fields.ux)
        .zip(&fields.uy)
        .enumerate()
    {
        let m = (ux * ux + uy * uy).sqrt() * 3f64.sqrt();
        let nan = !(r.is_finite() && m.is_finite()) || *r <= 0.0;
        if nan {
            return (f64::INFINITY, k % nx, y0 + k / nx, true);
        }
        if m > worst.0 {
            worst = (m, k % nx, y0 + k / nx, false);
        }
    }
    worst
}

/// Rows swept per call of the idle work while waiting for IBM partners (a few µs each).
const IDLE_ROWS: usize = 8;

/// The idle work of a coupled step: sweep the next [`IDLE_ROWS`] of the force-free rows
/// `free` after the first `done`, adding the time to `spent` s; false when none are left.
fn sweep_some(slab: &mut FluidSlab, free: &[usize], done: &mut usize, spent: &mut f64) -> bool {
    if *done == free.len() {
        return false;
    }
    let t = Instant::now();
    let end = (*done + IDLE_ROWS).min(free.len());
    slab.sweep_rows(&free[*done..end]);
    *done = end;
    *spent += t.elapsed().as_secs_f64();
    true
}

/// Run a case on the ranks of `world` (every rank calls this).
pub fn run(
    world: &SimpleCommunicator,
    case: &Case,
    opts: &RunOptions,
) -> Result<RunReport, RunError> {
    if !case.fluid.enabled {
        return run_dem_only(world, case, opts);
    }
    let derived = Derived::new(case)?;
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    if size > derived.ny {
        return Err(RunError::TooManyRanks {
            ranks: size,
            rows: derived.ny,
        });
    }
    let dir = opts.out.clone().unwrap_or_else(|| case.output_dir());
    let periodic_y = case.boundary.bottom_is_periodic();
    // The row split; re-split by cost during the run when particles move (`[balance]`),
    // so the output and checkpoint closures read it when they run.
    let decomp_cell =
        std::cell::RefCell::new(Decomposition::new(derived.ny, size, rank, periodic_y));
    let decomp = decomp_cell.borrow().clone();
    let mut slab = FluidSlab::new(&derived, &decomp, case.fluid.magic);
    apply_initial(&mut slab, case, &derived, &decomp);
    let mut particles = if case.particles.is_empty() {
        None
    } else {
        let w = super::particles::build_world(case)?;
        Some(super::particles::ParticleCoupling::new(
            case, &derived, w, rank, size,
        )?)
    };
    // Restart: the populations and the step of the checkpoint replace the initial state.
    let (start, m0, mut output) = match &opts.restart {
        None => {
            // Fails before any computing when the directory cannot be written.
            let output = FieldOutput::new(world, &dir)?;
            let m0 = parallel::ordered_row_sum(world, &macroscopic::row_masses(&slab.pops));
            (0, m0, output)
        }
        Some(r) => {
            let path = match r {
                Restart::File(p) => p.clone(),
                Restart::Latest => io::checkpoint::latest_checkpoint(&dir)?,
            };
            let meta = super::checkpoint::restore(
                world,
                &path,
                &derived,
                &decomp,
                &mut slab,
                particles.as_mut(),
            )?;
            let output = FieldOutput::resume(world, &dir, meta.step)?;
            if rank == 0 {
                tracing::info!(
                    "restarting from {} (step {}, t = {:.6e} s)",
                    path.display(),
                    meta.step,
                    meta.time
                );
            }
            (meta.step, meta.mass0, output)
        }
    };

    let threads = rayon::current_num_threads() as u64;
    let mut fields = Fields::default();
    let write = |output: &mut FieldOutput,
                 slab: &mut FluidSlab,
                 fields: &mut Fields,
                 particles: &Option<super::particles::ParticleCoupling>,
                 step: u64| {
        let decomp = decomp_cell.borrow();
        slab.fields(world, &decomp, fields);
        let (ids, offsets, vertices) = match particles {
            Some(pc) => pc.polygons(world),
            None => (Vec::new(), vec![0], Vec::new()),
        };
        let (rho, u) = physical(fields, case.fluid.rho, derived.c);
        let snap = FieldSnapshot {
            case_name: &case.name,
            step,
            time: step as f64 * derived.dt,
            dt: derived.dt,
            h: derived.h,
            origin: [0.5 * derived.h, 0.5 * derived.h],
            nx: derived.nx,
            ny: derived.ny,
            y0: decomp.y0,
            ny_local: decomp.ny,
            rho: &rho,
            u: &u,
            git_revision: GIT_REV,
            ranks: size as u64,
            threads,
            particles: ParticlePolygons {
                ids: &ids,
                offsets: &offsets,
                vertices: &vertices,
            },
        };
        output.write(world, &snap).map(|_| ())
    };
    // The fluid, and the particle coupling's state when there are particles.
    let checkpoint = |slab: &FluidSlab,
                      particles: &Option<super::particles::ParticleCoupling>,
                      step: u64|
     -> Result<Option<PathBuf>, RunError> {
        let decomp = decomp_cell.borrow();
        let p = super::checkpoint::save(
            world,
            &dir,
            case,
            &derived,
            &decomp,
            slab,
            particles.as_ref(),
            step,
            m0,
        )?;
        if rank == 0 {
            io::checkpoint::prune_checkpoints(&dir, case.checkpoint.keep)?;
        }
        Ok(Some(p))
    };

    if case.output.fields && start == 0 {
        write(&mut output, &mut slab, &mut fields, &particles, 0)?;
    }
    let particle_every = particle_cadence(case, derived.dt, derived.steps);
    let png_every = (case.output.png_interval > 0.0)
        .then(|| ((case.output.png_interval / derived.dt).round() as u64).max(1));
    let png = |slab: &mut FluidSlab,
               fields: &mut Fields,
               particles: &Option<super::particles::ParticleCoupling>,
               step: u64| {
        let decomp = decomp_cell.borrow();
        slab.fields(world, &decomp, fields);
        let speed: Vec<f64> = fields
            .ux
            .iter()
            .zip(&fields.uy)
            .map(|(x, y)| x.hypot(*y) * derived.c)
            .collect();
        let outlines: Vec<Vec<[f64; 2]>> = match particles {
            Some(pc) => pc.outlines(world),
            None => Vec::new(),
        };
        if let Some(all) = parallel::gather_rows_to_root(world, &speed) {
            let refs: Vec<&[[f64; 2]]> = outlines.iter().map(|v| &v[..]).collect();
            let view = io::png::SnapshotView {
                nx: derived.nx,
                ny: derived.ny,
                h: derived.h,
                origin: [0.5 * derived.h, 0.5 * derived.h],
                speed: &all,
                vmax: None,
                polygons: &refs,
                time: step as f64 * derived.dt,
                title: &case.name,
                scale: 0,
            };
            let path = dir.join(format!("snapshot_{step:08}.png"));
            // A picture is a convenience: failing to write one warns, it does not stop the run.
            if let Err(e) = io::png::write_snapshot_png(&path, &view) {
                tracing::warn!("{e}");
            }
        }
    };
    if png_every.is_some() && start == 0 {
        png(&mut slab, &mut fields, &particles, 0);
    }
    let mut csv = match (&particles, rank == 0) {
        // A restart keeps the rows up to its step and drops any after it (no duplicates).
        // Rows after the last sample on the cadence go too (the interrupted run's final
        // row), so the file equals an uninterrupted run's.
        (Some(_), true) if start > 0 => Some(io::ParticleCsv::open_for_restart(
            dir.join("particles.csv"),
            start / particle_every * particle_every,
        )?),
        (Some(_), true) => Some(io::ParticleCsv::create(dir.join("particles.csv"))?),
        _ => None,
    };
    // particles.csv rows: gathered from the owners (collective), appended by rank 0.
    let append_rows = |csv: &mut Option<io::ParticleCsv>,
                       pc: &super::particles::ParticleCoupling,
                       step: u64|
     -> Result<(), RunError> {
        let rows = pc.csv_rows(world);
        if let (Some(c), Some(rows)) = (csv.as_mut(), rows) {
            c.append(step, step as f64 * derived.dt, &rows)?;
        }
        Ok(())
    };
    if let (Some(pc), 0) = (&particles, start) {
        append_rows(&mut csv, pc, 0)?;
    }
    let signals = super::signals::Signals::install();
    let ck_every = (case.checkpoint.interval > 0.0)
        .then(|| ((case.checkpoint.interval / derived.dt).round() as u64).max(1));
    let mut last_ck_wall = Instant::now();
    let mut progress = Progressor::new(
        rank == 0,
        case.output.progress,
        derived.steps,
        derived.cells as f64,
        case.output.log_every,
    );
    let resplits = std::cell::Cell::new(0u64);
    world.barrier();
    let t0 = Instant::now();
    // summary.json of this run after `steps` steps (collective).
    let summary =
        |slab: &FluidSlab, steps: u64, ok: bool, message: Option<String>, stages: &StageSeconds| {
            let d = decomp_cell.borrow();
            write_summary(
                world,
                case,
                &dir,
                steps,
                start,
                &derived,
                t0,
                m0,
                slab,
                (d.starts(), resplits.get()),
                stages,
                ok,
                message,
            )
        };
    let mut near = crate::lbm::RowSpans::default();
    // Own rows without / with IBM force this step.
    let (mut free, mut forced): (Vec<usize>, Vec<usize>) = (Vec::new(), Vec::new());
    let (mut early, mut swept): (Vec<usize>, Vec<bool>) = (Vec::new(), Vec::new());
    let mut maybe = RowSpans::default();
    // Free rows the pool sweeps beside the forcing (with more than one thread).
    let mut beside_rows = usize::MAX;
    // Rows out of every particle's reach the pool sweeps beside the DEM (likewise).
    let mut beside_dem = 0;
    let mut last_dem_s = 0.0;
    // The DEM of a step takes at least this long (s) before rows are swept beside it.
    const BESIDE_DEM_MIN_S: f64 = 1e-4;
    // The force field's buffers between the forcing and the sweep, which zeroes them where
    // it used them: they come back to the forcing all zero (or, at the first step, empty),
    // so it need not clear them.
    let mut force_buf: (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    slab.clear_force = true;
    // The next step's ρ/u* near the particles that the sweep of the forced rows formed
    // (`NextMoments`, one thread): its spans and rows, valid for the next step only and
    // while the row split stays.
    let mut formed_spans = RowSpans::default();
    let mut formed_rows: Vec<bool> = Vec::new();
    let mut formed_valid = false;
    let rebalance_due = |step: u64| {
        size > 1 && case.balance.every > 0 && (step == start || step % case.balance.every == 0)
    };
    // Wall time per stage on this rank (summary.json `stage_seconds`): `lap` adds the time
    // since the last mark to a stage.
    let mut stages = StageSeconds::default();
    let mut mark = Instant::now();
    let lap = |mark: &mut Instant| {
        let now = Instant::now();
        let s = (now - *mark).as_secs_f64();
        *mark = now;
        s
    };
    for step in start + 1..=derived.steps {
        if let Some(pc) = particles.as_mut().filter(|_| rebalance_due(step - 1)) {
            // Before the step: the particles migrate at its selection.
            let mut d = decomp_cell.borrow_mut();
            if let Some(r) =
                super::balance::rebalance(world, case, &mut d, &mut slab, pc, &mut near)
            {
                formed_valid = false;
                resplits.set(resplits.get() + 1);
                if rank == 0 {
                    tracing::debug!(
                        "step {step}: rows re-split by cost, imbalance {:.3} -> {:.3}, starts {:?}",
                        r.imbalance.0,
                        r.imbalance.1,
                        r.starts
                    );
                }
            }
        }
        let decomp = decomp_cell.borrow().clone();
        stages.checks_output += lap(&mut mark);
        if let Some(pc) = particles.as_mut() {
            // S3–S8, then S9 on the pre-forcing fluid state u* (body force only). The rows
            // without IBM force do not depend on the particles: those out of every
            // particle's reach (whatever the sub-cycles do) are swept while this rank
            // waits for another's sub-cycles, the other force-free rows during the forcing
            // (on the worker threads beside it, or on one thread while this rank waits for
            // its IBM partners), the rest after it (each row once; the same bits as one
            // sweep). The halo comes first, so any row can be swept.
            slab.fill_halo(world, &decomp);
            stages.fields += lap(&mut mark);
            let local = |e: super::particles::ParticleError| {
                on_rank(step, derived.dt, decomp.rank, e.into())
            };
            // The selection's checks are made from gathered data, alike on every rank.
            pc.begin_dem(world)?;
            pc.cells_maybe_needed(&decomp, &mut maybe);
            early.clear();
            early.extend((0..decomp.ny).filter(|&y| maybe.row(y).is_empty()));
            let (mut early_done, mut early_s) = (0, 0.0);
            if rayon::current_num_threads() > 1 && last_dem_s > BESIDE_DEM_MIN_S {
                // A pool thread sweeps rows out of every particle's reach while this one
                // does the DEM (as many as it got through in the last step's DEM time, as
                // beside the forcing below): a resting pile's sub-cycles take several
                // times a sweep. Not for a DEM step shorter than handing the rows over
                // costs (particles far apart). The same bits in any grouping.
                early_done = beside_dem.min(early.len());
                let t = Instant::now();
                let mut work_s = 0.0;
                let (r, sweep_s) = slab.sweep_rows_beside(&early[..early_done], || {
                    let r = pc.finish_dem(world, &mut || false);
                    work_s = t.elapsed().as_secs_f64();
                    r
                });
                r.map_err(local)?;
                early_s = t.elapsed().as_secs_f64() - work_s;
                last_dem_s = work_s;
                beside_dem = beside_share(early_done, sweep_s, work_s, early.len());
            } else {
                let t = Instant::now();
                let mut idle = || sweep_some(&mut slab, &early, &mut early_done, &mut early_s);
                pc.finish_dem(world, &mut idle).map_err(local)?;
                last_dem_s = t.elapsed().as_secs_f64() - early_s;
            }
            let dem = lap(&mut mark);
            stages.dem += dem - early_s;
            stages.sweep += early_s;
            pc.cells_needed(&decomp, &mut near);
            pc.check_within_reach(&decomp, &near, &maybe)
                .map_err(local)?;
            let (first, win) = pc.windows_mut(&decomp);
            let formed = formed_valid.then_some((&formed_spans, &formed_rows[..]));
            slab.fields_into(world, &decomp, &near, first, win, formed);
            formed_valid = false;
            stages.fields += lap(&mut mark);
            swept.clear();
            swept.resize(decomp.ny, false);
            for &y in &early[..early_done] {
                swept[y] = true;
            }
            free.clear();
            forced.clear();
            for (y, &done_early) in swept.iter().enumerate() {
                match (near.row(y).is_empty(), done_early) {
                    (true, false) => free.push(y),
                    (true, true) => {}
                    (false, _) => forced.push(y),
                }
            }
            let (mut done, mut idle_s) = (0, 0.0);
            let force_zeroed = slab.clear_force;
            if rayon::current_num_threads() > 1 {
                // One pool thread sweeps free rows while this one does the forcing, as
                // many as it got through in the last step's forcing time; the rest of the
                // free rows, and the forced ones, are swept by all threads after it.
                // (Handing it all the free rows left this thread idle for most of them:
                // 0.41–0.65 ms for the sweep beside a 0.18–0.29 ms forcing, 200 × 800.)
                // Timing decides only the grouping of the rows: the same bits.
                done = beside_rows.min(free.len());
                let t = Instant::now();
                let mut work_s = 0.0;
                let (r, sweep_s) = slab.sweep_rows_beside(&free[..done], || {
                    let r = pc.force_field_into(
                        world,
                        &decomp,
                        &mut force_buf,
                        force_zeroed,
                        &mut || false,
                    );
                    work_s = t.elapsed().as_secs_f64();
                    r
                });
                r.map_err(local)?;
                beside_rows = beside_share(done, sweep_s, work_s, free.len());
            } else {
                let mut idle = || sweep_some(&mut slab, &free, &mut done, &mut idle_s);
                pc.force_field_into(world, &decomp, &mut force_buf, force_zeroed, &mut idle)
                    .map_err(local)?;
            }
            slab.force_field = Some(std::mem::take(&mut force_buf));
            slab.force_near = Some(std::mem::take(&mut near));
            // The rows with force before the loads' exchange, whose wait the remaining
            // free rows fill: the forcing and the forced rows' sweep are one stretch of
            // work between two synchronisations, so one rank's larger forcing and
            // another's larger sweep even out.
            let t = Instant::now();
            if rayon::current_num_threads() == 1 {
                // Form the next step's ρ/u* of these rows on the way (in cache now).
                if let Some(n) = slab.force_near.as_ref() {
                    formed_spans.clone_from(n);
                }
                formed_rows.clear();
                formed_rows.resize(decomp.ny, false);
                let (first, out) = pc.windows_mut(&decomp);
                let mut next = crate::lbm::NextMoments {
                    out,
                    first_row: first,
                    done: &mut formed_rows,
                };
                slab.sweep_rows_with_moments(&forced, &mut next);
                formed_valid = true;
            } else {
                slab.sweep_rows(&forced);
            }
            idle_s += t.elapsed().as_secs_f64();
            let mut idle = || sweep_some(&mut slab, &free, &mut done, &mut idle_s);
            pc.exchange_loads(world, &mut idle).map_err(local)?;
            let forcing = lap(&mut mark);
            stages.forcing += forcing - idle_s;
            stages.sweep += idle_s;
            slab.sweep_rows(&free[done..]);
            slab.finish_step();
        } else {
            slab.step(world, &decomp);
        }
        stages.sweep += lap(&mut mark);
        // Outputs and guards see u* (the IBM force of the next step is not known yet). The
        // force buffers go back to the forcing, the spans are kept (no allocation per step).
        if let Some(f) = slab.force_field.take() {
            // Every row was swept: the sweep zeroed the field where it was non-zero.
            force_buf = f;
        }
        if let Some(s) = slab.force_near.take() {
            near = s;
        }
        let last = step == derived.steps;
        if let Some(pc) = &particles {
            if last || step % particle_every == 0 {
                // Rank 0 alone writes: its failure must not leave the others waiting.
                append_rows(&mut csv, pc, step)
                    .map_err(|e| on_rank(step, derived.dt, decomp.rank, e))?;
            }
        }
        if step % case.limits.check_every == 0 || last {
            slab.fields(world, &decomp, &mut fields);
            let (bad, x, y, nan) = worst_cell(&fields, derived.nx, decomp.y0);
            let global = parallel::max_f64(world, bad);
            if nan || global > case.limits.mach {
                // Agree on the place: the lowest rank holding the worst value reports it.
                let mine = if bad == global {
                    rank as f64
                } else {
                    f64::INFINITY
                };
                let who = -parallel::max_f64(world, -mine);
                let mut loc = [x as f64, y as f64, nan as u8 as f64];
                world
                    .process_at_rank(who as i32)
                    .broadcast_into(&mut loc[..]);
                progress.finish();
                if case.output.fields {
                    // The fields at the failing step help find the cause; earlier output stays.
                    let _ = write(&mut output, &mut slab, &mut fields, &particles, step);
                }
                let (x, y, nan) = (loc[0] as usize, loc[1] as usize, loc[2] != 0.0);
                let err = RunError::Blowup {
                    step,
                    time: step as f64 * derived.dt,
                    what: if nan {
                        "NaN or non-positive density".into()
                    } else {
                        format!(
                            "Mach number {global:.3} > limits.mach = {}",
                            case.limits.mach
                        )
                    },
                    x,
                    y,
                    px: (x as f64 + 0.5) * derived.h,
                    py: (y as f64 + 0.5) * derived.h,
                    hint:
                        "likely cause: velocity too high for the lattice (refine domain.h, lower \
                           fluid.tau or the driving) or τ too close to 0.5"
                            .into(),
                };
                summary(&slab, step, false, Some(err.to_string()), &stages)?;
                return Err(err);
            }
        }
        if step % case.limits.check_every == 0 || last {
            if let Some((what, hint)) = particles.as_ref().and_then(|pc| pc.guard(world, case)) {
                progress.finish();
                if let Some(pc) = &particles {
                    append_rows(&mut csv, pc, step)?;
                }
                if case.output.fields {
                    let _ = write(&mut output, &mut slab, &mut fields, &particles, step);
                }
                let err = RunError::ParticleGuard {
                    step,
                    time: step as f64 * derived.dt,
                    what,
                    hint,
                };
                summary(&slab, step, false, Some(err.to_string()), &stages)?;
                return Err(err);
            }
        }
        if png_every.is_some_and(|k| step % k == 0) || (last && png_every.is_some()) {
            png(&mut slab, &mut fields, &particles, step);
        }
        if case.output.fields && (last || derived.output_every.is_some_and(|k| step % k == 0)) {
            // Parallel HDF5, but the XDMF index is rank 0's alone (see `RunError::OnRank`).
            write(&mut output, &mut slab, &mut fields, &particles, step)
                .map_err(|e| on_rank(step, derived.dt, rank, e.into()))?;
        }
        // One reduction per step decides, on every rank alike, whether a signal arrived and
        // whether the wall-clock checkpoint is due.
        let wall_due = case.checkpoint.wall_interval > 0.0
            && last_ck_wall.elapsed().as_secs_f64() >= case.checkpoint.wall_interval;
        let mut flags = [signals.pending() as u8 as f64, wall_due as u8 as f64];
        parallel::max_f64s(world, &mut flags);
        if flags[0] != 0.0 && !last {
            progress.finish();
            let p = checkpoint(&slab, &particles, step)?;
            let signal = signals.name().to_string();
            let msg = match &p {
                Some(p) => format!(
                    "stopped by {signal} at step {step} (t = {:.6e} s); checkpoint {}; continue with --restart latest",
                    step as f64 * derived.dt,
                    p.display()
                ),
                None => format!(
                    "stopped by {signal} at step {step} (t = {:.6e} s); no checkpoint written",
                    step as f64 * derived.dt
                ),
            };
            let (wall, mlups, drift, stage_seconds) =
                summary(&slab, step, false, Some(msg), &stages)?;
            return Ok(RunReport {
                steps: step,
                wall,
                mlups,
                mass_drift: drift,
                stage_seconds,
                dir,
                outcome: Outcome::Interrupted {
                    signal,
                    checkpoint: p,
                },
            });
        }
        if !last && (flags[1] != 0.0 || ck_every.is_some_and(|k| step % k == 0)) {
            checkpoint(&slab, &particles, step).map_err(|e| on_rank(step, derived.dt, rank, e))?;
            last_ck_wall = Instant::now();
        }
        progress.update(step, step - start, step as f64 * derived.dt);
        stages.checks_output += lap(&mut mark);
    }
    progress.finish();
    if case.checkpoint.at_end && derived.steps > start {
        checkpoint(&slab, &particles, derived.steps)
            .map_err(|e| on_rank(derived.steps, derived.dt, rank, e))?;
    }
    let (wall, mlups, drift, stage_seconds) = summary(&slab, derived.steps, true, None, &stages)?;
    Ok(RunReport {
        steps: derived.steps,
        wall,
        mlups,
        mass_drift: drift,
        stage_seconds,
        dir,
        outcome: Outcome::Completed,
    })
}

#[allow(clippy::too_many_arguments)]
fn write_summary(
    world: &SimpleCommunicator,
    case: &Case,
    dir: &std::path::Path,
    steps: u64,
    start: u64,
    derived: &Derived,
    t0: Instant,
    m0: f64,
    slab: &FluidSlab,
    split: (&[usize], u64),
    stages: &StageSeconds,
    ok: bool,
    message: Option<String>,
) -> Result<(f64, f64, f64, Vec<StageSeconds>), RunError> {
    let m1 = parallel::ordered_row_sum(world, &macroscopic::row_masses(&slab.pops));
    let wall = parallel::max_f64(world, t0.elapsed().as_secs_f64());
    let mlups = derived.cells as f64 * steps.saturating_sub(start) as f64 / wall.max(1e-12) / 1e6;
    let drift = (m1 - m0) / m0;
    let stage_seconds: Vec<StageSeconds> = parallel::all_gather_f64(world, &stages.to_array())
        .chunks(StageSeconds::COUNT)
        .map(StageSeconds::from_array)
        .collect();
    if world.rank() == 0 {
        let s = RunSummary {
            stage_seconds: stage_seconds.clone(),
            row_starts: split.0.iter().map(|&y| y as u64).collect(),
            row_resplits: split.1,
            case_name: case.name.clone(),
            steps,
            simulated_time_s: steps as f64 * derived.dt,
            wall_time_s: wall,
            mlups,
            ranks: world.size() as u64,
            threads: rayon::current_num_threads() as u64,
            mass_drift: drift,
            ended_normally: ok,
            message,
        };
        io::write_summary(dir.join("summary.json"), &s)?;
    }
    Ok((wall, mlups, drift, stage_seconds))
}

/// Steps between `particles.csv` rows: `output.particle_interval`, or 200 rows per run.
pub fn particle_cadence(case: &Case, dt: f64, steps: u64) -> u64 {
    match case.output.particle_interval {
        Some(t) => ((t / dt).round() as u64).max(1),
        None => (steps / 200).max(1),
    }
}

/// Set the initial populations from `[initial]` (equilibrium of the given state).
fn apply_initial(slab: &mut FluidSlab, case: &Case, d: &Derived, decomp: &Decomposition) {
    let (nx, ny) = (d.nx as f64, d.ny as f64);
    match case.initial {
        Initial::Rest => {}
        Initial::Uniform { velocity } => {
            let (ux, uy) = (d.vel(velocity[0]), d.vel(velocity[1]));
            macroscopic::initialise(&mut slab.pops, decomp.y0, |_, _| (1.0, ux, uy));
        }
        Initial::TaylorGreen { u0 } => {
            let u0 = d.vel(u0);
            let (kx, ky) = (
                2.0 * std::f64::consts::PI / nx,
                2.0 * std::f64::consts::PI / ny,
            );
            macroscopic::initialise(&mut slab.pops, decomp.y0, |x, y| {
                let (x, y) = (x + 0.5, y + 0.5);
                let ux = u0 * (kx * x).sin() * (ky * y).cos();
                let uy = -u0 * (kx / ky) * (kx * x).cos() * (ky * y).sin();
                // p = ρ₀ u0²/4 (cos 2kx + (kx/ky)² cos 2ky), ρ = 1 + 3p.
                let p = 0.25
                    * u0
                    * u0
                    * ((2.0 * kx * x).cos() + (kx / ky).powi(2) * (2.0 * ky * y).cos());
                (1.0 + 3.0 * p, ux, uy)
            });
        }
    }
    slab.invalidate_halo();
}

/// A run without fluid (`fluid.enabled = false`): the DEM alone with outer step `time.dt`,
/// writing `particles.csv` and `summary.json`.
fn run_dem_only(
    world: &SimpleCommunicator,
    case: &Case,
    opts: &RunOptions,
) -> Result<RunReport, RunError> {
    let dt = case
        .time
        .dt
        .expect("validated: time.dt is set when the fluid is off");
    let steps = (case.time.end / dt - 1e-9).ceil().max(1.0) as u64;
    let dir = opts.out.clone().unwrap_or_else(|| case.output_dir());
    if opts.restart.is_some() {
        return Err(RunError::Restart {
            path: dir,
            reason: "restarting a DEM-only run is not supported yet".into(),
        });
    }
    let rank0 = world.rank() == 0;
    let checked = if rank0 {
        io::check_writable_dir(&dir).err().map(|e| e.to_string())
    } else {
        None
    };
    // Every rank must learn the outcome, so none computes after rank 0 failed.
    if parallel::any(world, checked.is_some()) {
        return Err(RunError::Io(io::IoError::NotWritable {
            path: dir.clone(),
            reason: checked.unwrap_or_else(|| "rank 0 could not write it".into()),
        }));
    }
    let mut w = super::particles::build_world(case)?;
    let mut ids: Vec<u64> = w.store().as_slice().iter().map(|p| p.id).collect();
    ids.sort_unstable();
    let every = particle_cadence(case, dt, steps);
    let rows = |w: &crate::dem::DemWorld| super::particles::particle_rows(w, &ids, None);
    let mut csv = if rank0 {
        Some(io::ParticleCsv::create(dir.join("particles.csv"))?)
    } else {
        None
    };
    if let Some(c) = csv.as_mut() {
        c.append(0, 0.0, &rows(&w))?;
    }
    let mut progress = Progressor::new(
        rank0,
        case.output.progress,
        steps,
        0.0,
        case.output.log_every,
    );
    let t0 = Instant::now();
    // summary.json after `steps` outer steps (collective); returns the wall time.
    let summary = |steps: u64, ok: bool, message: Option<String>| -> Result<f64, RunError> {
        let wall = parallel::max_f64(world, t0.elapsed().as_secs_f64());
        if rank0 {
            let s = RunSummary {
                row_starts: Vec::new(),
                row_resplits: 0,
                stage_seconds: Vec::new(),
                case_name: case.name.clone(),
                steps,
                simulated_time_s: steps as f64 * dt,
                wall_time_s: wall,
                mlups: 0.0,
                ranks: world.size() as u64,
                threads: rayon::current_num_threads() as u64,
                mass_drift: 0.0,
                ended_normally: ok,
                message,
            };
            io::write_summary(dir.join("summary.json"), &s)?;
        }
        Ok(wall)
    };
    for step in 1..=steps {
        w.advance(dt)
            .map_err(super::particles::ParticleError::from)?;
        if step % case.limits.check_every == 0 || step == steps {
            if let Some((what, hint)) = particle_guard(&w, case) {
                progress.finish();
                if let Some(c) = csv.as_mut() {
                    // The state at the failing step, for diagnosis.
                    c.append(step, step as f64 * dt, &rows(&w))?;
                }
                let err = RunError::ParticleGuard {
                    step,
                    time: step as f64 * dt,
                    what,
                    hint,
                };
                summary(step, false, Some(err.to_string()))?;
                return Err(err);
            }
        }
        if let Some(c) = csv.as_mut() {
            if step == steps || step % every == 0 {
                c.append(step, step as f64 * dt, &rows(&w))?;
            }
        }
        progress.update(step, step, step as f64 * dt);
    }
    progress.finish();
    let wall = summary(steps, true, Some("DEM only (fluid.enabled = false)".into()))?;
    Ok(RunReport {
        steps,
        wall,
        mlups: 0.0,
        mass_drift: 0.0,
        stage_seconds: Vec::new(),
        dir,
        outcome: Outcome::Completed,
    })
}

/// A guard violation found by [`guard_hit`]: kind 0 = particle `a` outside the domain at
/// (v0, v1) m; 1 = particles `a`, `b` overlapping by the fraction v0 of the smaller area;
/// 2 = particle `a` and wall `b` likewise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuardHit {
    kind: u8,
    a: u64,
    b: u64,
    v: [f64; 2],
}

impl GuardHit {
    /// Words of [`GuardHit::encode`].
    pub const WORDS: usize = 5;

    /// As f64 words for a gather (ids are exact below 2^53).
    pub fn encode(&self) -> Vec<f64> {
        vec![
            self.kind as f64,
            self.a as f64,
            self.b as f64,
            self.v[0],
            self.v[1],
        ]
    }

    /// Inverse of [`GuardHit::encode`].
    pub fn decode(w: &[f64]) -> Self {
        GuardHit {
            kind: w[0] as u8,
            a: w[1] as u64,
            b: w[2] as u64,
            v: [w[3], w[4]],
        }
    }

    /// The order in which violations are reported: leaving particles by id, then pair
    /// overlaps, then wall overlaps, by key.
    pub fn key(&self) -> (u8, u64, u64) {
        (self.kind, self.a, self.b)
    }

    /// (what happened, likely cause).
    pub fn describe(&self, case: &Case) -> (String, String) {
        let limit = case.limits.max_overlap;
        match self.kind {
            0 => (
                format!(
                    "particle {} left the domain at ({:.6e}, {:.6e}) m",
                    self.a, self.v[0], self.v[1]
                ),
                "likely cause: contacts too soft for the speeds (dem.kn) or an open side (dem.walls)".into(),
            ),
            k => {
                let who = if k == 2 {
                    format!("particle {} and a wall", self.a)
                } else {
                    format!("particles {} and {}", self.a, self.b)
                };
                (
                    format!(
                        "{who} overlap by {:.1} % of the smaller area (limits.max_overlap = {limit})",
                        100.0 * self.v[0]
                    ),
                    "likely cause: dem.kn too small for the impact speeds, or dem.dt_safety too large".into(),
                )
            }
        }
    }
}

/// The first guard violation among the particles owned in `w` and the contacts recorded
/// there (see [`GuardHit::key`] for the order), or `None`.
pub fn guard_hit(w: &crate::dem::DemWorld, case: &Case) -> Option<GuardHit> {
    let (lx, ly) = (case.domain.lx, case.domain.ly);
    let mut ps: Vec<&crate::dem::Particle> = w
        .store()
        .as_slice()
        .iter()
        .filter(|p| p.role == crate::dem::Role::Owned)
        .collect();
    ps.sort_by_key(|p| p.id);
    // A periodic side is no boundary: the DEM wraps centroids across it.
    let per = w.settings().periodic;
    for p in &ps {
        let x = p.pos;
        let out_x = !per.x && (x.x < 0.0 || x.x > lx);
        let out_y = !per.y && (x.y < 0.0 || x.y > ly);
        if !(x.x.is_finite() && x.y.is_finite()) || out_x || out_y {
            return Some(GuardHit {
                kind: 0,
                a: p.id,
                b: 0,
                v: [x.x, x.y],
            });
        }
    }
    let area = |id: u64| w.particle(id).map(|p| p.area());
    let wall_base = crate::dem::friction::WALL_KEY_BASE;
    let limit = case.limits.max_overlap;
    for h in [w.pair_history(), w.wall_history()] {
        for ((a, b), states) in h.iter() {
            let overlap: f64 = states.iter().map(|s| s.area).sum();
            let (reference, kind) = if b >= wall_base {
                (area(a), 2)
            } else {
                (area(a).zip(area(b)).map(|(x, y)| x.min(y)), 1)
            };
            if let Some(r) = reference {
                if overlap > limit * r {
                    return Some(GuardHit {
                        kind,
                        a,
                        b,
                        v: [overlap / r, 0.0],
                    });
                }
            }
        }
    }
    None
}

/// The first guard violation of a world holding every particle: (what, likely cause).
pub fn particle_guard(w: &crate::dem::DemWorld, case: &Case) -> Option<(String, String)> {
    guard_hit(w, case).map(|g| g.describe(case))
}
