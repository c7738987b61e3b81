//! The particle state of a checkpoint as typed HDF5 datasets (checkpoint format 3, issue
//! #23 item 3), so h5py or any HDF5 reader gets arrays, and a restart reads the same
//! arrays back. Format 2 packed the state as JSON bytes in a `u64` dataset, readable only
//! by this program; [`super`] still loads those.
//!
//! Layout, in the group [`GROUP`] (`particle_state/`), particles in id order, SI units per
//! unit depth (2D: forces N/m, torques N, energies J/m):
//!
//! * `id` (n) u64;
//! * `pos` (m), `vel` (m/s), `vel_prev` (m/s, the lagged velocity of the fluid force),
//!   `ext_force` (N/m, the hydrodynamic force held over the sub-steps), `contact_force`
//!   (N/m, cached), `hydro_accel` (m/s², lagged): (n, 2) f64;
//! * `theta` (rad), `omega` (rad/s), `omega_prev`, `ext_torque` (N), `contact_torque`,
//!   `hydro_alpha` (rad/s²), `contact_potential` (J/m, the particle's share),
//!   `fluid_work` (J/m, cumulative): (n) f64;
//! * `pair_history/` and `wall_history/` — the tangential contact histories, Eq. 8 of the
//!   paper: `keys` (k, 2) u64 (the pair's ids; for a wall, the particle id and
//!   `WALL_KEY_BASE + side`), `ends` (k) u64 (one past each key's last state, increasing),
//!   `point` (m, 2) m, `width` (m) m, `area` (m) m², `area_max` (m) m², `spring` (m, 2) m,
//!   `sliding` (m) u64 (0 or 1);
//! * coupled runs only: `loads` (n, 3) f64 [F_x N/m, F_y N/m, T N], the loads of the last
//!   IBM step; `inside_prev` (n, 3) f64 (lattice units, the lagged inside-momentum sums; absent
//!   before the first IBM step);
//! * attributes `time` (s), `steps`, `potential` (J/m), `forces_valid` (0/1) and, coupled,
//!   `n_sub`.
//!
//! Every dataset has a `crc32` attribute, the CRC-32 of its little-endian bytes, checked on
//! reading, so a damaged state is refused naming the dataset. Every rank reads the whole
//! state (it is small next to the populations) and keeps what it owns.

use std::path::Path;

use crate::coupling::particles::CouplingState;
use crate::dem::{ContactHistory, ContactState, DemState, ParticleMotion};
use crate::geometry::Vec2;
use crate::ibm::HydroLoad;
use crate::io::{H5Reader, H5Writer, IoError};

/// The group of the typed particle state.
pub const GROUP: &str = "particle_state";

fn crc_u64(v: &[u64]) -> u64 {
    let mut h = crc32fast::Hasher::new();
    for x in v {
        h.update(&x.to_le_bytes());
    }
    h.finalize() as u64
}

fn put_f64(w: &mut H5Writer, name: &str, shape: &[usize], v: &[f64]) -> Result<(), IoError> {
    w.write_small_f64(name, shape, v)?;
    w.write_attr_u64(name, "crc32", crate::io::checkpoint::crc_f64(v) as u64)
}

fn put_u64(w: &mut H5Writer, name: &str, shape: &[usize], v: &[u64]) -> Result<(), IoError> {
    w.write_small_u64(name, shape, v)?;
    w.write_attr_u64(name, "crc32", crc_u64(v))
}

/// Write `dem` (and, for a coupled run, the coupling's loads and lagged sums) under
/// [`GROUP`]. Collective: every rank passes the same state.
pub fn write(
    w: &mut H5Writer,
    dem: &DemState,
    coupling: Option<&CouplingState>,
) -> Result<(), IoError> {
    let g = GROUP;
    let ps = &dem.particles;
    let n = ps.len();
    w.create_group(g)?;
    // Taken apart field by field, so a field added to ParticleMotion fails to compile
    // here until it is written (and read back in `read_motion`).
    let mut cols = Motions::with_capacity(n);
    for m in ps {
        cols.push(m);
    }
    put_u64(w, &format!("{g}/id"), &[n], &cols.id)?;
    for (name, v) in [
        ("pos", &cols.pos),
        ("vel", &cols.vel),
        ("vel_prev", &cols.vel_prev),
        ("ext_force", &cols.ext_force),
        ("contact_force", &cols.contact_force),
        ("hydro_accel", &cols.hydro_accel),
    ] {
        put_f64(w, &format!("{g}/{name}"), &[n, 2], v)?;
    }
    for (name, v) in [
        ("theta", &cols.theta),
        ("omega", &cols.omega),
        ("omega_prev", &cols.omega_prev),
        ("ext_torque", &cols.ext_torque),
        ("contact_torque", &cols.contact_torque),
        ("hydro_alpha", &cols.hydro_alpha),
        ("contact_potential", &cols.contact_potential),
        ("fluid_work", &cols.fluid_work),
    ] {
        put_f64(w, &format!("{g}/{name}"), &[n], v)?;
    }
    for (name, h) in [
        ("pair_history", &dem.pair_history),
        ("wall_history", &dem.wall_history),
    ] {
        write_history(w, &format!("{g}/{name}"), h)?;
    }
    w.write_attr_f64(g, "time", dem.time)?;
    w.write_attr_u64(g, "steps", dem.steps)?;
    w.write_attr_f64(g, "potential", dem.potential)?;
    w.write_attr_u64(g, "forces_valid", dem.forces_valid as u64)?;
    if let Some(c) = coupling {
        let loads: Vec<f64> = c
            .loads
            .iter()
            .flat_map(|l| [l.force[0], l.force[1], l.torque])
            .collect();
        put_f64(w, &format!("{g}/loads"), &[c.loads.len(), 3], &loads)?;
        if let Some(inside) = &c.inside_prev {
            let v: Vec<f64> = inside.iter().flatten().copied().collect();
            put_f64(w, &format!("{g}/inside_prev"), &[inside.len(), 3], &v)?;
        }
        w.write_attr_u64(g, "n_sub", c.n_sub as u64)?;
    }
    Ok(())
}

/// The particle motions as columns (vectors interleaved x, y).
#[derive(Default)]
struct Motions {
    id: Vec<u64>,
    pos: Vec<f64>,
    vel: Vec<f64>,
    vel_prev: Vec<f64>,
    ext_force: Vec<f64>,
    contact_force: Vec<f64>,
    hydro_accel: Vec<f64>,
    theta: Vec<f64>,
    omega: Vec<f64>,
    omega_prev: Vec<f64>,
    ext_torque: Vec<f64>,
    contact_torque: Vec<f64>,
    hydro_alpha: Vec<f64>,
    contact_potential: Vec<f64>,
    fluid_work: Vec<f64>,
}

impl Motions {
    fn with_capacity(n: usize) -> Self {
        let mut m = Motions::default();
        m.id.reserve(n);
        m
    }

    fn push(&mut self, m: &ParticleMotion) {
        let ParticleMotion {
            id,
            pos,
            theta,
            vel,
            omega,
            vel_prev,
            omega_prev,
            ext_force,
            ext_torque,
            contact_force,
            contact_torque,
            hydro_accel,
            hydro_alpha,
            contact_potential,
            fluid_work,
        } = *m;
        self.id.push(id);
        for (col, v) in [
            (&mut self.pos, pos),
            (&mut self.vel, vel),
            (&mut self.vel_prev, vel_prev),
            (&mut self.ext_force, ext_force),
            (&mut self.contact_force, contact_force),
            (&mut self.hydro_accel, hydro_accel),
        ] {
            col.extend_from_slice(&[v.x, v.y]);
        }
        for (col, v) in [
            (&mut self.theta, theta),
            (&mut self.omega, omega),
            (&mut self.omega_prev, omega_prev),
            (&mut self.ext_torque, ext_torque),
            (&mut self.contact_torque, contact_torque),
            (&mut self.hydro_alpha, hydro_alpha),
            (&mut self.contact_potential, contact_potential),
            (&mut self.fluid_work, fluid_work),
        ] {
            col.push(v);
        }
    }

    /// Particle `k` (the columns have been checked to hold n entries each).
    fn motion(&self, k: usize) -> ParticleMotion {
        let v2 = |c: &[f64]| Vec2::new(c[2 * k], c[2 * k + 1]);
        ParticleMotion {
            id: self.id[k],
            pos: v2(&self.pos),
            theta: self.theta[k],
            vel: v2(&self.vel),
            omega: self.omega[k],
            vel_prev: v2(&self.vel_prev),
            omega_prev: self.omega_prev[k],
            ext_force: v2(&self.ext_force),
            ext_torque: self.ext_torque[k],
            contact_force: v2(&self.contact_force),
            contact_torque: self.contact_torque[k],
            hydro_accel: v2(&self.hydro_accel),
            hydro_alpha: self.hydro_alpha[k],
            contact_potential: self.contact_potential[k],
            fluid_work: self.fluid_work[k],
        }
    }
}

fn write_history(w: &mut H5Writer, g: &str, h: &ContactHistory) -> Result<(), IoError> {
    w.create_group(g)?;
    let (mut keys, mut ends) = (Vec::new(), Vec::new());
    let (mut point, mut spring, mut sliding) = (Vec::new(), Vec::new(), Vec::new());
    let (mut width, mut area, mut area_max) = (Vec::new(), Vec::new(), Vec::new());
    for (key, states) in h.iter() {
        keys.extend_from_slice(&[key.0, key.1]);
        for s in states {
            let ContactState {
                point: p,
                width: wd,
                area: a,
                area_max: am,
                spring: sp,
                sliding: sl,
            } = *s;
            point.extend_from_slice(&[p.x, p.y]);
            spring.extend_from_slice(&[sp.x, sp.y]);
            width.push(wd);
            area.push(a);
            area_max.push(am);
            sliding.push(sl as u64);
        }
        ends.push(width.len() as u64);
    }
    let (k, m) = (ends.len(), width.len());
    put_u64(w, &format!("{g}/keys"), &[k, 2], &keys)?;
    put_u64(w, &format!("{g}/ends"), &[k], &ends)?;
    put_f64(w, &format!("{g}/point"), &[m, 2], &point)?;
    put_f64(w, &format!("{g}/spring"), &[m, 2], &spring)?;
    put_f64(w, &format!("{g}/width"), &[m], &width)?;
    put_f64(w, &format!("{g}/area"), &[m], &area)?;
    put_f64(w, &format!("{g}/area_max"), &[m], &area_max)?;
    put_u64(w, &format!("{g}/sliding"), &[m], &sliding)?;
    Ok(())
}

/// Reads the datasets of one state, each checked against its checksum and length.
struct Source<'a> {
    r: &'a mut H5Reader,
    path: &'a Path,
}

impl Source<'_> {
    fn corrupt(&self, what: String) -> IoError {
        IoError::Corrupt {
            path: self.path.to_path_buf(),
            what,
        }
    }

    fn check_crc(&self, name: &str, got: u64) -> Result<(), IoError> {
        let stored = self
            .r
            .attr_u64(name, "crc32")
            .map_err(|e| self.corrupt(format!("{name} has no readable crc32 ({e})")))?;
        if stored != got {
            return Err(self.corrupt(format!("{name} fails its checksum")));
        }
        Ok(())
    }

    fn check_len(&self, name: &str, got: usize, want: usize) -> Result<(), IoError> {
        if got != want {
            return Err(self.corrupt(format!("{name} holds {got} values, {want} expected")));
        }
        Ok(())
    }

    fn f64s(&mut self, name: &str, want: Option<usize>) -> Result<Vec<f64>, IoError> {
        let v = self
            .r
            .read_all_f64(name)
            .map_err(|e| self.corrupt(format!("{name} unreadable ({e})")))?;
        self.check_crc(name, crate::io::checkpoint::crc_f64(&v) as u64)?;
        if let Some(n) = want {
            self.check_len(name, v.len(), n)?;
        }
        Ok(v)
    }

    fn u64s(&mut self, name: &str, want: Option<usize>) -> Result<Vec<u64>, IoError> {
        let v = self
            .r
            .read_all_u64(name)
            .map_err(|e| self.corrupt(format!("{name} unreadable ({e})")))?;
        self.check_crc(name, crc_u64(&v))?;
        if let Some(n) = want {
            self.check_len(name, v.len(), n)?;
        }
        Ok(v)
    }

    fn attr_u64(&self, name: &str) -> Result<u64, IoError> {
        self.r
            .attr_u64(GROUP, name)
            .map_err(|e| self.corrupt(format!("{GROUP}: attribute {name} unreadable ({e})")))
    }

    fn attr_f64(&self, name: &str) -> Result<f64, IoError> {
        self.r
            .attr_f64(GROUP, name)
            .map_err(|e| self.corrupt(format!("{GROUP}: attribute {name} unreadable ({e})")))
    }

    fn history(&mut self, g: &str) -> Result<ContactHistory, IoError> {
        let keys = self.u64s(&format!("{g}/keys"), None)?;
        let k = keys.len() / 2;
        self.check_len(&format!("{g}/keys"), keys.len(), 2 * k)?;
        let ends = self.u64s(&format!("{g}/ends"), Some(k))?;
        let m = ends.last().copied().unwrap_or(0) as usize;
        let point = self.f64s(&format!("{g}/point"), Some(2 * m))?;
        let spring = self.f64s(&format!("{g}/spring"), Some(2 * m))?;
        let width = self.f64s(&format!("{g}/width"), Some(m))?;
        let area = self.f64s(&format!("{g}/area"), Some(m))?;
        let area_max = self.f64s(&format!("{g}/area_max"), Some(m))?;
        let sliding = self.u64s(&format!("{g}/sliding"), Some(m))?;
        let mut h = ContactHistory::new();
        let mut start = 0usize;
        let mut prev: Option<(u64, u64)> = None;
        let mut states = Vec::new();
        for (j, end) in ends.iter().enumerate() {
            let end = *end as usize;
            let key = (keys[2 * j], keys[2 * j + 1]);
            if end < start || prev.is_some_and(|p| p >= key) {
                return Err(self.corrupt(format!(
                    "{g}: keys not increasing or ends not monotone at entry {j}"
                )));
            }
            states.clear();
            states.extend((start..end).map(|s| ContactState {
                point: Vec2::new(point[2 * s], point[2 * s + 1]),
                width: width[s],
                area: area[s],
                area_max: area_max[s],
                spring: Vec2::new(spring[2 * s], spring[2 * s + 1]),
                sliding: sliding[s] != 0,
            }));
            h.push_slice(key, &states);
            start = end;
            prev = Some(key);
        }
        Ok(h)
    }
}

/// Whether the checkpoint open in `r` holds a typed particle state.
pub fn present(r: &H5Reader) -> bool {
    r.exists(&format!("{GROUP}/id"))
}

/// Read the DEM state written by [`write`], every dataset verified.
pub fn read_dem(r: &mut H5Reader, path: &Path) -> Result<DemState, IoError> {
    let g = GROUP;
    let mut s = Source { r, path };
    let id = s.u64s(&format!("{g}/id"), None)?;
    let n = id.len();
    let mut cols = Motions {
        id,
        ..Default::default()
    };
    for (name, col) in [
        ("pos", &mut cols.pos),
        ("vel", &mut cols.vel),
        ("vel_prev", &mut cols.vel_prev),
        ("ext_force", &mut cols.ext_force),
        ("contact_force", &mut cols.contact_force),
        ("hydro_accel", &mut cols.hydro_accel),
    ] {
        *col = s.f64s(&format!("{g}/{name}"), Some(2 * n))?;
    }
    for (name, col) in [
        ("theta", &mut cols.theta),
        ("omega", &mut cols.omega),
        ("omega_prev", &mut cols.omega_prev),
        ("ext_torque", &mut cols.ext_torque),
        ("contact_torque", &mut cols.contact_torque),
        ("hydro_alpha", &mut cols.hydro_alpha),
        ("contact_potential", &mut cols.contact_potential),
        ("fluid_work", &mut cols.fluid_work),
    ] {
        *col = s.f64s(&format!("{g}/{name}"), Some(n))?;
    }
    let pair_history = s.history(&format!("{g}/pair_history"))?;
    let wall_history = s.history(&format!("{g}/wall_history"))?;
    Ok(DemState {
        particles: (0..n).map(|k| cols.motion(k)).collect(),
        pair_history,
        wall_history,
        potential: s.attr_f64("potential")?,
        forces_valid: s.attr_u64("forces_valid")? != 0,
        time: s.attr_f64("time")?,
        steps: s.attr_u64("steps")?,
    })
}

/// Read the coupled state written by [`write`] with a [`CouplingState`], every dataset
/// verified.
pub fn read_coupling(r: &mut H5Reader, path: &Path) -> Result<CouplingState, IoError> {
    let dem = read_dem(r, path)?;
    let n = dem.particles.len();
    let g = GROUP;
    let inside_name = format!("{g}/inside_prev");
    let has_inside = r.exists(&inside_name);
    let mut s = Source { r, path };
    let l = s.f64s(&format!("{g}/loads"), Some(3 * n))?;
    let loads = l
        .chunks_exact(3)
        .map(|c| HydroLoad {
            force: [c[0], c[1]],
            torque: c[2],
        })
        .collect();
    let inside_prev = if has_inside {
        let v = s.f64s(&inside_name, Some(3 * n))?;
        Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    } else {
        None
    };
    let n_sub = s.attr_u64("n_sub")? as usize;
    Ok(CouplingState {
        dem,
        loads,
        inside_prev,
        n_sub,
    })
}

/// The DEM state of the checkpoint file `path` (any format, opened serially: for tests and
/// tools; a restart reads it collectively through [`super::restore`]).
pub fn read_dem_file(path: &Path) -> Result<DemState, IoError> {
    let mut r = H5Reader::open_serial(path)?;
    if present(&r) {
        return read_dem(&mut r, path);
    }
    let json = super::unpack_json(&mut r, path, super::DEM_STATE)?;
    json_state(path, json)
}

/// The coupled particle state of the checkpoint file `path` (any format, opened serially).
pub fn read_coupling_file(path: &Path) -> Result<CouplingState, IoError> {
    let mut r = H5Reader::open_serial(path)?;
    if present(&r) {
        return read_coupling(&mut r, path);
    }
    let json = super::unpack_json(&mut r, path, super::PARTICLES_STATE)?;
    json_state(path, json)
}

fn json_state<T: serde::de::DeserializeOwned>(
    path: &Path,
    json: Option<Vec<u8>>,
) -> Result<T, IoError> {
    let corrupt = |what: String| IoError::Corrupt {
        path: path.to_path_buf(),
        what,
    };
    let bytes = json.ok_or_else(|| corrupt("no particle state".into()))?;
    serde_json::from_slice(&bytes).map_err(|e| corrupt(format!("particle state unreadable: {e}")))
}
