//! The outputs of a run, the same hooks for every kind of run: field snapshots and the
//! XDMF index, PNG pictures, `particles.csv`, checkpoints and `summary.json`. Each reads
//! the state from the [`Stepper`] (and its row split) when it runs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use mpi::topology::{Communicator, SimpleCommunicator};

use super::report::{RunError, GIT_REV};
use super::stepper::{Kind, Stepper};
use crate::config::{Case, Derived};
use crate::io::{self, FieldOutput, FieldSnapshot, ParticlePolygons, RunSummary, StageSeconds};
use crate::lbm::{macroscopic, Fields};
use crate::parallel;

/// What [`Outputs::summary`] reports: wall time (s), MLUPS, relative mass drift and the
/// stage seconds of every rank.
pub type SummaryFigures = (f64, f64, f64, Vec<StageSeconds>);

/// The time grid of a run.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    /// Outer step, s.
    pub dt: f64,
    /// Steps to `time.end`.
    pub steps: u64,
    /// Lattice cells (0 without fluid), for MLUPS.
    pub cells: f64,
}

impl Clock {
    /// The time grid of `case`: the lattice's (`derived`), or for a DEM-only run `time.dt`
    /// and [`dem_only_steps`].
    pub fn of(case: &Case, derived: Option<&Derived>) -> Self {
        match derived {
            Some(d) => Clock {
                dt: d.dt,
                steps: d.steps,
                cells: d.cells as f64,
            },
            None => {
                let dt = case
                    .time
                    .dt
                    .expect("validated: time.dt is set when the fluid is off");
                Clock {
                    dt,
                    steps: dem_only_steps(case.time.end, dt),
                    cells: 0.0,
                }
            }
        }
    }
}

/// Outer steps of a DEM-only run to `end` s with steps of `dt` s: ⌈end/dt⌉, at least 1
/// (an end a rounding error past a multiple of `dt` adds no step).
pub fn dem_only_steps(end: f64, dt: f64) -> u64 {
    (end / dt - 1e-9).ceil().max(1.0) as u64
}

/// The PNG colour scale's top (m/s), the same on every rank and for every frame, fresh run or
/// restart: `output.png_speed_max`, else twice the case's speed estimate
/// ([`super::particles::settling::speed_estimate`], from the case's own particles, not the
/// run's state), else `None` (each frame's maximum: a case that sets no speed).
fn png_speed_max(case: &Case, d: &Derived) -> Option<f64> {
    if let Some(v) = case.output.png_speed_max {
        return Some(v);
    }
    let (u, _) = super::particles::settling::case_speed_estimate(case, d);
    (u > 0.0).then_some(2.0 * u)
}

/// The output files of a run and what they need besides the state.
pub struct Outputs<'a> {
    world: &'a SimpleCommunicator,
    case: &'a Case,
    /// The lattice (`None` for DEM-only runs).
    derived: Option<&'a Derived>,
    /// Output directory.
    pub dir: PathBuf,
    /// The outer step, s.
    dt: f64,
    /// The first step of this run (the checkpoint's after a restart).
    start: u64,
    /// Lattice mass at step 0.
    m0: f64,
    /// Field snapshots and `fields.xdmf` (runs with fluid).
    fields_out: Option<FieldOutput>,
    /// `particles.csv`, on rank 0 of runs with particles.
    csv: Option<io::ParticleCsv>,
    /// Steps between `particles.csv` rows.
    pub particle_every: u64,
    /// The last step whose rows `particles.csv` got.
    csv_step: Option<u64>,
    /// Scratch for the macroscopic fields.
    fields: Fields,
    /// Wall clock of the time loop.
    t0: Instant,
    /// Row re-splits so far.
    pub resplits: u64,
    /// The PNG colour scale's top (m/s), fixed for the run (`None`: each frame's maximum).
    png_vmax: Option<f64>,
    /// `particles.h5`, on rank 0 of runs with particles (flushed by `&self` hooks too).
    series: std::cell::RefCell<Option<io::ParticleSeries>>,
    /// The directory's ownership (lock and manifest), held by rank 0 for the run.
    rundir: Option<io::RunDir>,
    /// The run id (every rank).
    run_id: String,
}

impl<'a> Outputs<'a> {
    /// The outputs of a run from step `start` (0 or a checkpoint's): checks the directory
    /// can be written (before any computing; collective), opens `particles.csv` (rank 0
    /// of a run with particles: created, or cut after the restart step's last sample so
    /// the file equals an uninterrupted run's) and resumes the XDMF index after a restart.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        world: &'a SimpleCommunicator,
        case: &'a Case,
        derived: Option<&'a Derived>,
        dir: PathBuf,
        clock: Clock,
        start: u64,
        m0: f64,
        particles: bool,
        (rundir, run_id): (Option<io::RunDir>, String),
    ) -> Result<Self, RunError> {
        let rank0 = world.rank() == 0;
        let fields_out = match (derived, start) {
            (None, _) => {
                let checked = rank0
                    .then(|| io::check_writable_dir(&dir).err().map(|e| e.to_string()))
                    .flatten();
                // Every rank must learn the outcome, so none computes after rank 0 failed.
                if parallel::any(world, checked.is_some()) {
                    return Err(RunError::Io(io::IoError::NotWritable {
                        path: dir.clone(),
                        reason: checked.unwrap_or_else(|| "rank 0 could not write it".into()),
                    }));
                }
                None
            }
            (Some(_), 0) => Some(FieldOutput::new(world, &dir)?),
            (Some(_), s) => Some(FieldOutput::resume(world, &dir, s)?),
        };
        let (dt, particle_every) = (clock.dt, particle_cadence(case, clock.dt, clock.steps));
        let csv_path = dir.join("particles.csv");
        let series_path = dir.join("particles.h5");
        let series = match (
            particles && rank0 && case.output.particle_series.hdf5(),
            start,
        ) {
            (false, _) => None,
            (true, 0) => Some(io::ParticleSeries::create(series_path).with_case(
                &case.text,
                &derived.map(|d| case_values(case, d)).unwrap_or_default(),
            )),
            (true, s) => Some(io::ParticleSeries::open_for_restart(
                series_path,
                s / particle_every * particle_every,
            )?),
        };
        let csv = match (
            particles && rank0 && case.output.particle_series.csv(),
            start,
        ) {
            (false, _) => None,
            (true, 0) => Some(io::ParticleCsv::create(csv_path)?),
            (true, s) => Some(io::ParticleCsv::open_for_restart(
                csv_path,
                s / particle_every * particle_every,
            )?),
        };
        let png_vmax = match derived {
            Some(d) if case.output.png_interval > 0.0 => png_speed_max(case, d),
            _ => None,
        };
        Ok(Self {
            world,
            case,
            derived,
            dir,
            dt,
            start,
            m0,
            fields_out,
            csv,
            particle_every,
            csv_step: None,
            fields: Fields::default(),
            t0: Instant::now(),
            resplits: 0,
            png_vmax,
            series: std::cell::RefCell::new(series),
            rundir,
            run_id,
        })
    }

    /// Start the wall clock of the time loop (after a barrier on runs with fluid).
    pub fn start_clock(&mut self) {
        self.t0 = Instant::now();
    }

    /// The outputs of step 0: fields, PNG, `particles.csv` rows, as the case asks.
    pub fn write_initial(&mut self, stepper: &mut Stepper) -> Result<(), RunError> {
        if self.case.output.fields {
            self.write_fields(stepper, 0)?;
        }
        if self.case.output.png_interval > 0.0 {
            self.write_png(stepper, 0);
        }
        self.append_particles(stepper, 0)
    }

    /// Write `fields_<step>.h5` and its XDMF entry (collective; parallel HDF5, the index
    /// rank 0's alone, see [`RunError::OnRank`]). Nothing for DEM-only runs.
    pub fn write_fields(&mut self, stepper: &mut Stepper, step: u64) -> Result<(), io::IoError> {
        let (Some(d), Some(out)) = (self.derived, self.fields_out.as_mut()) else {
            return Ok(());
        };
        let world = self.world;
        let (slab, decomp) = stepper.slab_and_decomp().expect("a run with fluid");
        slab.fields(world, decomp, &mut self.fields);
        let decomp = decomp.clone();
        let (ids, offsets, vertices) = match stepper.coupling() {
            Some(pc) => pc.polygons(world),
            None => (Vec::new(), vec![0], Vec::new()),
        };
        let (rho, u) = physical(&self.fields, self.case.fluid.rho, d.c);
        // Derived fields: p − p₀ = c_s² (ρ − ρ_f) with c_s² = c²/3; the vorticity with the
        // neighbour slabs' rows; the particles' cover of the cells.
        let rho_f = self.case.fluid.rho;
        let pressure: Vec<f64> = rho.iter().map(|r| (r - rho_f) * d.c * d.c / 3.0).collect();
        let nx = d.nx;
        let (below, above) =
            parallel::rows::neighbour_rows(world, &decomp, &u[..2 * nx], &u[u.len() - 2 * nx..]);
        let vorticity = macroscopic::vorticity(
            &u,
            nx,
            d.h,
            self.case.boundary.left_is_periodic(),
            below.as_deref(),
            above.as_deref(),
        );
        let solid = match stepper.coupling() {
            Some(pc) => pc.solid_fraction(decomp.y0, decomp.ny, &offsets, &vertices),
            None => Vec::new(),
        };
        let values = case_values(self.case, d);
        let snap = FieldSnapshot {
            case_name: &self.case.name,
            step,
            time: step as f64 * d.dt,
            dt: d.dt,
            h: d.h,
            origin: [0.5 * d.h, 0.5 * d.h],
            nx: d.nx,
            ny: d.ny,
            y0: decomp.y0,
            ny_local: decomp.ny,
            rho: &rho,
            u: &u,
            git_revision: GIT_REV,
            ranks: world.size() as u64,
            threads: rayon::current_num_threads() as u64,
            particles: ParticlePolygons {
                ids: &ids,
                offsets: &offsets,
                vertices: &vertices,
            },
            derived: io::fields::DerivedFields {
                pressure: &pressure,
                vorticity: &vorticity,
                solid_fraction: &solid,
            },
            case: io::fields::CaseAttributes {
                text: &self.case.text,
                values: &values,
            },
        };
        out.write(world, &snap)?;
        // The particles of the same step as VTK PolyData (rank 0).
        if let Some(pc) = stepper.coupling() {
            let rows = pc.csv_rows(world);
            if let Some(rows) = rows {
                let set = io::vtkhdf::PolygonSet {
                    offsets: &offsets,
                    vertices: &vertices,
                    rows: &rows,
                };
                io::vtkhdf::write_particles(
                    &self.dir,
                    step,
                    step as f64 * d.dt,
                    &set,
                    &self.case.text,
                    &values,
                )?;
            }
        }
        Ok(())
    }

    /// Write `snapshot_<step>.png`, the speed with the particles' outlines (collective,
    /// drawn by rank 0). A picture is a convenience: failing to write one warns, it does
    /// not stop the run. Nothing for DEM-only runs.
    pub fn write_png(&mut self, stepper: &mut Stepper, step: u64) {
        let Some(d) = self.derived else {
            return;
        };
        let world = self.world;
        let (slab, decomp) = stepper.slab_and_decomp().expect("a run with fluid");
        slab.fields(world, decomp, &mut self.fields);
        let f = &self.fields;
        let speed: Vec<f64> =
            f.ux.iter()
                .zip(&f.uy)
                .map(|(x, y)| x.hypot(*y) * d.c)
                .collect();
        let outlines: Vec<Vec<[f64; 2]>> = match stepper.coupling() {
            Some(pc) => pc.outlines(world),
            None => Vec::new(),
        };
        if let Some(all) = parallel::gather_rows_to_root(world, &speed) {
            let refs: Vec<&[[f64; 2]]> = outlines.iter().map(|v| &v[..]).collect();
            let view = io::png::SnapshotView {
                nx: d.nx,
                ny: d.ny,
                h: d.h,
                origin: [0.5 * d.h, 0.5 * d.h],
                speed: &all,
                vmax: self.png_vmax,
                polygons: &refs,
                time: step as f64 * d.dt,
                title: &self.case.name,
                scale: 0,
            };
            let path = self.dir.join(format!("snapshot_{step:08}.png"));
            if let Err(e) = io::png::write_snapshot_png(&path, &view) {
                tracing::warn!("{e}");
            }
        }
    }

    /// Append the `particles.csv` rows of `step`, gathered from the owners (collective),
    /// written by rank 0; a step already appended is not appended again.
    pub fn append_particles(&mut self, stepper: &Stepper, step: u64) -> Result<(), RunError> {
        if !stepper.has_particles() || self.csv_step == Some(step) {
            return Ok(());
        }
        self.csv_step = Some(step);
        let rows = stepper.csv_rows(self.world, self.world.rank() == 0);
        if let Some(rows) = rows {
            let time = step as f64 * self.dt;
            if let Some(c) = self.csv.as_mut() {
                c.append(step, time, &rows)?;
            }
            if let Some(s) = self.series.get_mut().as_mut() {
                s.push(step, time, &rows)?;
            }
        }
        Ok(())
    }

    /// Write the pending samples of `particles.h5` (rank 0; atomic). Called before every
    /// checkpoint, so the file holds every sample up to it, and at the end.
    pub fn flush_series(&self) -> Result<(), RunError> {
        if let Some(s) = self.series.borrow_mut().as_mut() {
            s.flush()?;
        }
        Ok(())
    }

    /// Write `checkpoint_<step>.h5` (collective), record it in the run manifest and prune
    /// this run's older ones beyond `checkpoint.keep` (never another run's); returns its
    /// path.
    pub fn checkpoint(&mut self, stepper: &Stepper, step: u64) -> Result<PathBuf, RunError> {
        // The series first: a restart from this checkpoint finds all its samples.
        self.flush_series()?;
        let (world, case, dir) = (self.world, self.case, &self.dir);
        let run_id = self.run_id.as_str();
        let p = match (&stepper.kind, self.derived) {
            (Kind::DemOnly(d), _) => {
                super::checkpoint::save_dem_only(world, dir, case, &d.world, self.dt, step, run_id)?
            }
            (_, Some(derived)) => {
                let slab = stepper.slab().expect("a run with fluid");
                let decomp = stepper.decomp().expect("a run with fluid");
                super::checkpoint::save(
                    world,
                    dir,
                    case,
                    derived,
                    decomp,
                    slab,
                    stepper.coupling(),
                    step,
                    self.m0,
                    run_id,
                )?
            }
            (_, None) => unreachable!("runs with fluid have a lattice"),
        };
        if let Some(rd) = self.rundir.as_mut() {
            let name = io::checkpoint::checkpoint_file_name(step);
            rd.record_checkpoint(&name, case.checkpoint.keep)?;
        }
        Ok(p)
    }

    /// Leave the `interrupted` marker naming the signal and checkpoint (rank 0).
    pub fn mark_interrupted(&self, line: &str) -> Result<(), RunError> {
        if let Some(rd) = &self.rundir {
            rd.mark_interrupted(line)?;
        }
        Ok(())
    }

    /// Write `summary.json` of this run after `steps` steps (collective): wall time, MLUPS,
    /// mass drift, the row split and the stage seconds of every rank (none for DEM-only
    /// runs, which report "DEM only" when they end normally without a message).
    pub fn summary(
        &self,
        stepper: &Stepper,
        steps: u64,
        ok: bool,
        message: Option<String>,
    ) -> Result<SummaryFigures, RunError> {
        let world = self.world;
        // The series' last samples; every rank learns whether rank 0 could write them.
        let flushed = self.flush_series();
        if parallel::any(world, flushed.is_err()) {
            return Err(flushed.err().unwrap_or_else(|| {
                RunError::Io(io::IoError::Invalid {
                    path: self.dir.join("particles.h5"),
                    what: "rank 0 could not write it".into(),
                })
            }));
        }
        let wall = parallel::max_f64(world, self.t0.elapsed().as_secs_f64());
        let (mlups, drift, stage_seconds, row_starts, message) =
            match (stepper.slab(), stepper.decomp(), self.derived) {
                (Some(slab), Some(decomp), Some(d)) => {
                    let m1 = parallel::ordered_row_sum(world, &macroscopic::row_masses(&slab.pops));
                    let run = steps.saturating_sub(self.start) as f64;
                    let mlups = d.cells as f64 * run / wall.max(1e-12) / 1e6;
                    let stages = stepper.timers.seconds().to_array();
                    let stage_seconds: Vec<StageSeconds> = parallel::all_gather_f64(world, &stages)
                        .chunks(StageSeconds::COUNT)
                        .map(StageSeconds::from_array)
                        .collect();
                    let starts = decomp.starts().iter().map(|&y| y as u64).collect();
                    (
                        mlups,
                        (m1 - self.m0) / self.m0,
                        stage_seconds,
                        starts,
                        message,
                    )
                }
                _ => {
                    let message = match (ok, message) {
                        (true, None) => Some("DEM only (fluid.enabled = false)".into()),
                        (_, m) => m,
                    };
                    (0.0, 0.0, Vec::new(), Vec::new(), message)
                }
            };
        if world.rank() == 0 {
            let s = RunSummary {
                stage_seconds: stage_seconds.clone(),
                row_starts,
                row_resplits: self.resplits,
                case_name: self.case.name.clone(),
                steps,
                simulated_time_s: steps as f64 * self.dt,
                wall_time_s: wall,
                mlups,
                ranks: world.size() as u64,
                threads: rayon::current_num_threads() as u64,
                mass_drift: drift,
                ended_normally: ok,
                message,
                ibm_forcing: stepper.coupling().and_then(|pc| pc.forcing_summary()),
            };
            io::write_summary(self.dir.join("summary.json"), &s)?;
        }
        Ok((wall, mlups, drift, stage_seconds))
    }

    /// Scratch for the macroscopic fields (the guards').
    pub fn scratch_fields(&mut self) -> &mut Fields {
        &mut self.fields
    }

    /// The output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Steps between `particles.csv` rows: `output.particle_interval`, or 200 rows per run.
pub fn particle_cadence(case: &Case, dt: f64, steps: u64) -> u64 {
    match case.output.particle_interval {
        Some(t) => ((t / dt).round() as u64).max(1),
        None => (steps / 200).max(1),
    }
}

/// Global density and velocity in physical units for output, from lattice fields.
/// The derived parameters every output file records (SI): h, Δt, τ, ν, ρ_f, h/Δt, the
/// lattice viscosity and the Mach limit.
pub fn case_values(case: &Case, d: &Derived) -> Vec<(&'static str, f64)> {
    vec![
        ("tau", d.tau),
        ("nu", case.fluid.nu),
        ("rho_fluid", case.fluid.rho),
        ("lattice_speed", d.c),
        ("nu_lattice", d.nu_lattice),
        ("mach_limit", case.limits.mach),
    ]
}

fn physical(fields: &Fields, rho_f: f64, c: f64) -> (Vec<f64>, Vec<f64>) {
    let rho: Vec<f64> = fields.rho.iter().map(|r| r * rho_f).collect();
    let mut u = Vec::with_capacity(2 * fields.ux.len());
    for (ux, uy) in fields.ux.iter().zip(&fields.uy) {
        u.push(ux * c);
        u.push(uy * c);
    }
    (rho, u)
}
