//! `particles.h5`: the particle time series and the energy budget, for runs too large for
//! `particles.csv` (10⁴ particles × 10³ samples is 10⁷ text rows), readable by h5py as
//! arrays.
//!
//! Layout (SI, per unit depth; n samples, P particles in id order):
//! - `step` (n) u64, `time` (n) s, `id` (P) u64;
//! - `x`, `y` (n, P) m, `theta` (n, P) rad, `vx`, `vy` (n, P) m/s, `omega` (n, P) rad/s,
//!   `fx`, `fy` (n, P) N/m and `torque` (n, P) N (the hydrodynamic load of `particles.csv`);
//! - `energy/` (n) J/m: `translational` Σ ½ m|V|², `rotational` Σ ½ Iω², `contact` (the
//!   contact potential), `gravity` −Σ (ρ_p − ρ_f) A g·x, `fluid_work` (the cumulative work
//!   of the fluid load since the start of the run), `total` = the first four, and
//!   `dissipated` = total(first sample) − fluid_work(first sample) + fluid_work − total: what
//!   contact damping, friction and the integrator took out (0 for an elastic, frictionless
//!   DEM-only run, to the integrator's error). The sums run over the particles in id
//!   order, so they do not depend on the decomposition.
//!
//! All datasets are extendible along the sample axis (chunked). Writing is atomic: rank 0
//! keeps the samples since the last flush in memory, and a flush (before every checkpoint,
//! at the end of the run, and when the pending samples pass [`FLUSH_BYTES`]) copies the file
//! to a temporary name, appends there and renames it over the old one, so a kill at any
//! moment leaves the previous complete file. A restart keeps the samples up to its step.

use std::path::{Path, PathBuf};

use super::{atomic, IoError, ParticleRow};

type Result<T> = std::result::Result<T, IoError>;

/// Pending bytes after which [`ParticleSeries::push`] flushes (bounds rank 0's memory).
pub const FLUSH_BYTES: usize = 64 << 20;

/// The per-particle datasets, in the order of [`per_particle`].
pub const PARTICLE_FIELDS: [&str; 9] =
    ["x", "y", "theta", "vx", "vy", "omega", "fx", "fy", "torque"];

/// The `energy/` datasets.
pub const ENERGY_FIELDS: [&str; 7] = [
    "translational",
    "rotational",
    "contact",
    "gravity",
    "fluid_work",
    "total",
    "dissipated",
];

fn per_particle(r: &ParticleRow) -> [f64; 9] {
    [r.x, r.y, r.theta, r.vx, r.vy, r.omega, r.fx, r.fy, r.torque]
}

/// One sample's energy budget (J/m), summed over the rows in id order; `dissipated` is
/// filled in by the series (it needs the first sample).
pub fn energy_sums(rows: &[ParticleRow]) -> [f64; 7] {
    let mut e = [0.0; 7];
    for r in rows {
        e[0] += r.energy.translational;
        e[1] += r.energy.rotational;
        e[2] += r.energy.contact;
        e[3] += r.energy.gravity;
        e[4] += r.energy.fluid_work;
    }
    e[5] = e[0] + e[1] + e[2] + e[3];
    e
}

/// The time series writer (rank 0).
pub struct ParticleSeries {
    path: PathBuf,
    /// Particle ids (fixed by the first sample).
    ids: Option<Vec<u64>>,
    /// Samples on disk.
    on_disk: usize,
    /// total − fluid_work of the first sample (the reference of `dissipated`).
    reference: Option<f64>,
    /// Pending samples: steps, times, per-particle values (sample-major, field-major within:
    /// [field][particle]), energy rows.
    steps: Vec<u64>,
    times: Vec<f64>,
    values: Vec<f64>,
    energy: Vec<[f64; 7]>,
    /// The case attributes of a new file: the case text and the derived values (SI), as
    /// on the field files ([`super::fields::CaseAttributes`]).
    case: Option<(String, Vec<(&'static str, f64)>)>,
}

impl ParticleSeries {
    /// A new series at `path` (an existing file there is replaced at the first flush).
    pub fn create(path: impl AsRef<Path>) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            ids: None,
            on_disk: 0,
            reference: None,
            steps: Vec::new(),
            times: Vec::new(),
            values: Vec::new(),
            energy: Vec::new(),
            case: None,
        }
    }

    /// Record the case on the file's root when it is created, as the field files do:
    /// `case` (the TOML text as run; a longer text goes on in `case_1`, … with
    /// `case_parts` their number) and one f64 attribute per derived value (e.g. `tau`,
    /// `nu` m²/s, `rho_fluid` kg/m³). A restarted run keeps the attributes of the file it
    /// continues.
    pub fn with_case(mut self, text: &str, values: &[(&'static str, f64)]) -> Self {
        self.case = Some((text.to_string(), values.to_vec()));
        self
    }

    /// The series of a run restarted from `last_step`: the samples of `path` with
    /// `step <= last_step` are kept (the later ones are dropped at the next flush), and the
    /// energy reference is the file's first sample. A missing file starts a new series (its
    /// `dissipated` then counts from the restart). Fails if the file cannot be read.
    pub fn open_for_restart(path: impl AsRef<Path>, last_step: u64) -> Result<Self> {
        let mut s = Self::create(path);
        if !s.path.exists() {
            return Ok(s);
        }
        let p = s.path.clone();
        let h5 = |what: &str, e: hdf5::Error| IoError::hdf5(&p, what.to_string(), e);
        let f = hdf5::File::open(&p).map_err(|e| h5("cannot open", e))?;
        let steps: Vec<u64> = f
            .dataset("step")
            .and_then(|d| d.read_raw())
            .map_err(|e| h5("cannot read step", e))?;
        let ids: Vec<u64> = f
            .dataset("id")
            .and_then(|d| d.read_raw())
            .map_err(|e| h5("cannot read id", e))?;
        s.on_disk = steps.partition_point(|&st| st <= last_step);
        if s.on_disk > 0 {
            let first = |name: &str| -> Result<f64> {
                let v: Vec<f64> = f
                    .dataset(&format!("energy/{name}"))
                    .and_then(|d| d.read_slice_1d(0..1))
                    .map(|a| a.to_vec())
                    .map_err(|e| h5(&format!("cannot read energy/{name}"), e))?;
                Ok(v[0])
            };
            s.reference = Some(first("total")? - first("fluid_work")?);
            s.ids = Some(ids);
        }
        Ok(s)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Samples written or pending.
    pub fn len(&self) -> usize {
        self.on_disk + self.steps.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Add the sample of `step` at `time` (s) from `rows` (id order); flushes when the
    /// pending samples pass [`FLUSH_BYTES`]. Fails if the particles are not those of the
    /// first sample.
    pub fn push(&mut self, step: u64, time: f64, rows: &[ParticleRow]) -> Result<()> {
        let ids: Vec<u64> = rows.iter().map(|r| r.id).collect();
        match &self.ids {
            None => self.ids = Some(ids),
            Some(known) if *known == ids => {}
            Some(known) => {
                return Err(IoError::invalid(
                    &self.path,
                    format!(
                    "step {step}: {} particles, the series has {} (particles.h5 needs a fixed set)",
                    ids.len(),
                    known.len()
                ),
                ))
            }
        }
        for k in 0..PARTICLE_FIELDS.len() {
            self.values.extend(rows.iter().map(|r| per_particle(r)[k]));
        }
        let mut e = energy_sums(rows);
        let reference = *self.reference.get_or_insert(e[5] - e[4]);
        e[6] = reference + e[4] - e[5];
        self.steps.push(step);
        self.times.push(time);
        self.energy.push(e);
        if self.values.len() * 8 > FLUSH_BYTES {
            self.flush()?;
        }
        Ok(())
    }

    /// Write the pending samples (atomically: a copy of the file with them appended replaces
    /// it). Nothing to do without pending samples or dropped ones.
    pub fn flush(&mut self) -> Result<()> {
        let Some(ids) = self.ids.clone() else {
            return Ok(());
        };
        let disk_len = if self.path.exists() {
            disk_samples(&self.path)?
        } else {
            0
        };
        if self.steps.is_empty() && disk_len == self.on_disk {
            return Ok(());
        }
        let tmp = atomic::temp_path(&self.path, &atomic::unique_tag());
        let r = self.write_to(&tmp, &ids);
        if let Err(e) = r {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        atomic::commit_temp(&tmp, &self.path)?;
        self.on_disk += self.steps.len();
        self.steps.clear();
        self.times.clear();
        self.values.clear();
        self.energy.clear();
        Ok(())
    }

    fn write_to(&self, tmp: &Path, ids: &[u64]) -> Result<()> {
        let h5 = |what: String, e: hdf5::Error| IoError::hdf5(tmp, what, e);
        let np = ids.len();
        let f = if self.on_disk > 0 {
            std::fs::copy(&self.path, tmp).map_err(|e| IoError::fs(tmp, "cannot copy to", e))?;
            hdf5::File::open_rw(tmp).map_err(|e| h5("cannot open".into(), e))?
        } else {
            let f = hdf5::File::create(tmp).map_err(|e| h5("cannot create".into(), e))?;
            create_layout(&f, ids).map_err(|e| h5("cannot create the datasets".into(), e))?;
            if let Some((text, values)) = &self.case {
                write_case(&f, text, values)
                    .map_err(|e| h5("cannot write the case attributes".into(), e))?;
            }
            f
        };
        let (n0, n) = (self.on_disk, self.on_disk + self.steps.len());
        let grow1 = |name: &str, data: &[f64]| -> Result<()> {
            let d = f
                .dataset(name)
                .map_err(|e| h5(format!("no dataset {name}"), e))?;
            d.resize(n)
                .map_err(|e| h5(format!("cannot resize {name}"), e))?;
            d.write_slice(data, n0..n)
                .map_err(|e| h5(format!("cannot write {name}"), e))
        };
        {
            let d = f
                .dataset("step")
                .map_err(|e| h5("no dataset step".into(), e))?;
            d.resize(n)
                .map_err(|e| h5("cannot resize step".into(), e))?;
            d.write_slice(&self.steps[..], n0..n)
                .map_err(|e| h5("cannot write step".into(), e))?;
        }
        grow1("time", &self.times)?;
        let m = self.steps.len();
        for (k, name) in PARTICLE_FIELDS.iter().enumerate() {
            // values: sample s, field k, particle i at (s · 9 + k) · np + i.
            let mut block = Vec::with_capacity(m * np);
            for s in 0..m {
                let at = (s * PARTICLE_FIELDS.len() + k) * np;
                block.extend_from_slice(&self.values[at..at + np]);
            }
            let view = ndarray::ArrayView2::from_shape((m, np), &block).expect("block is m × np");
            let d = f
                .dataset(name)
                .map_err(|e| h5(format!("no dataset {name}"), e))?;
            d.resize((n, np))
                .map_err(|e| h5(format!("cannot resize {name}"), e))?;
            d.write_slice(view, (n0..n, ..))
                .map_err(|e| h5(format!("cannot write {name}"), e))?;
        }
        for (k, name) in ENERGY_FIELDS.iter().enumerate() {
            let col: Vec<f64> = self.energy.iter().map(|e| e[k]).collect();
            grow1(&format!("energy/{name}"), &col)?;
        }
        f.flush().map_err(|e| h5("cannot flush".into(), e))?;
        Ok(())
    }
}

/// The case attributes on the root of `f` (see [`ParticleSeries::with_case`]).
fn write_case(f: &hdf5::File, text: &str, values: &[(&'static str, f64)]) -> hdf5::Result<()> {
    let string = |name: &str, s: &str| -> hdf5::Result<()> {
        let v: hdf5::types::VarLenUnicode = s.replace('\0', "").parse().expect("no NUL");
        f.new_attr::<hdf5::types::VarLenUnicode>()
            .create(name)?
            .write_scalar(&v)
    };
    let parts = super::fields::case_parts(text);
    string("case", parts[0])?;
    if parts.len() > 1 {
        f.new_attr::<u64>()
            .create("case_parts")?
            .write_scalar(&(parts.len() as u64))?;
        for (k, p) in parts.iter().enumerate().skip(1) {
            string(&format!("case_{k}"), p)?;
        }
    }
    for (name, v) in values {
        f.new_attr::<f64>().create(*name)?.write_scalar(v)?;
    }
    Ok(())
}

/// Samples in the file at `path` (the length of `step`).
fn disk_samples(path: &Path) -> Result<usize> {
    let f = hdf5::File::open(path).map_err(|e| IoError::hdf5(path, "cannot open", e))?;
    let d = f
        .dataset("step")
        .map_err(|e| IoError::hdf5(path, "no dataset step", e))?;
    Ok(d.shape().first().copied().unwrap_or(0))
}

/// The empty extendible datasets of a new file, with their units as attributes.
fn create_layout(f: &hdf5::File, ids: &[u64]) -> hdf5::Result<()> {
    let np = ids.len().max(1);
    let chunk = (4096 / np).clamp(1, 1024);
    let unit = |d: &hdf5::Dataset, u: &str| -> hdf5::Result<()> {
        let v: hdf5::types::VarLenUnicode = u.parse().expect("no NUL in units");
        d.new_attr::<hdf5::types::VarLenUnicode>()
            .create("units")?
            .write_scalar(&v)
    };
    let d = f
        .new_dataset::<u64>()
        .chunk(1024)
        .shape(0..)
        .create("step")?;
    unit(&d, "-")?;
    let d = f
        .new_dataset::<f64>()
        .chunk(1024)
        .shape(0..)
        .create("time")?;
    unit(&d, "s")?;
    let d = f.new_dataset::<u64>().shape(ids.len()).create("id")?;
    d.write_raw(ids)?;
    let units = ["m", "m", "rad", "m/s", "m/s", "rad/s", "N/m", "N/m", "N"];
    for (name, u) in PARTICLE_FIELDS.iter().zip(units) {
        let d = f
            .new_dataset::<f64>()
            .chunk((chunk, ids.len().max(1)))
            .shape((0.., ids.len()))
            .create(*name)?;
        unit(&d, u)?;
    }
    let g = f.create_group("energy")?;
    for name in ENERGY_FIELDS {
        let d = g.new_dataset::<f64>().chunk(1024).shape(0..).create(name)?;
        unit(&d, "J/m")?;
    }
    Ok(())
}
