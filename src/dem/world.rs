//! [`DemWorld`]: particles, walls, contacts and the velocity-Verlet time integration
//! (paper, Fig. 3, S3–S8), with sub-cycling inside an outer (LBM) step.
//!
//! One DEM step of length Δt (velocity Verlet, symplectic in translation and rotation, energy
//! error O(Δt²) for conservative forces):
//!
//! 1. kick: V ← V + (Δt/2) F/m, ω ← ω + (Δt/2) M/I (forces of the previous evaluation);
//! 2. drift: x ← x + Δt V, θ ← θ + Δt ω; update world vertices and AABBs (S8, S3);
//! 3. forces at the new positions (S4–S6); the tangential increment uses the mid-step
//!    velocities of 1., which is the relative displacement over the step;
//! 4. kick: V ← V + (Δt/2) F/m, ω ← ω + (Δt/2) M/I (S7).
//!
//! F = F_contact + F_ext + (ρ_p − ρ_f) A_p g: the external force/torque (hydrodynamic, N/m and
//! N) is set by the coupling once per outer step and held constant through the sub-cycles; the
//! buoyant weight uses the `fluid_density` setting (0 for a dry granular run).
//! Only owned, non-fixed particles move; the parallel layer can call the three stages
//! ([`DemWorld::kick`], [`DemWorld::drift`], [`DemWorld::compute_forces`]) separately to
//! exchange ghost states between them.

use std::sync::Arc;

use crate::dem::broadphase::BroadPhase;
use crate::dem::contact::{region_force, ContactParams};
use crate::dem::friction::{
    inverse_point_mass, match_regions_into, tangential_dashpot, tangential_mass,
    tangential_update_damped, torque_of, ContactHistory, ContactState, WALL_KEY_BASE,
};
use crate::dem::particle::{Particle, ParticleStore, Role, StoreError};
use crate::dem::timestep::{critical_time_step, TimeStepEstimate, DEFAULT_SAFETY};
use crate::geometry::{
    halfplane_overlaps_ccw_into, polygon_overlaps_ccw_into, GeometryError, OverlapRegion,
    OverlapScratch, Polygon, Vec2,
};

/// The time-evolving part of one particle (see [`DemWorld::export_state`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ParticleMotion {
    /// Particle id.
    pub id: u64,
    /// Centroid, m.
    pub pos: Vec2,
    /// Angle, rad.
    pub theta: f64,
    /// Velocity, m/s.
    pub vel: Vec2,
    /// Angular velocity, rad/s.
    pub omega: f64,
    /// Velocity before the last outer step, m/s.
    pub vel_prev: Vec2,
    /// Angular velocity before the last outer step, rad/s.
    pub omega_prev: f64,
    /// External (hydrodynamic) force, N/m.
    pub ext_force: Vec2,
    /// External torque, N.
    pub ext_torque: f64,
    /// Cached contact force of the last evaluation, N/m.
    pub contact_force: Vec2,
    /// Cached contact torque, N.
    pub contact_torque: f64,
    /// Hydrodynamic acceleration of the last outer step with the virtual mass, m/s².
    #[serde(default)]
    pub hydro_accel: Vec2,
    /// Hydrodynamic angular acceleration of the last outer step, rad/s².
    #[serde(default)]
    pub hydro_alpha: f64,
}

impl ParticleMotion {
    /// The motion of `p`.
    pub fn of(p: &Particle) -> Self {
        ParticleMotion {
            id: p.id,
            pos: p.pos,
            theta: p.theta,
            vel: p.vel,
            omega: p.omega,
            vel_prev: p.vel_prev,
            omega_prev: p.omega_prev,
            ext_force: p.ext_force,
            ext_torque: p.ext_torque,
            contact_force: p.contact_force,
            contact_torque: p.contact_torque,
            hydro_accel: p.hydro_accel,
            hydro_alpha: p.hydro_alpha,
        }
    }

    /// Set `p`'s motion to this one and refresh its geometry (the id is not changed).
    pub fn apply(&self, p: &mut Particle) {
        p.pos = self.pos;
        p.theta = self.theta;
        p.vel = self.vel;
        p.omega = self.omega;
        p.vel_prev = self.vel_prev;
        p.omega_prev = self.omega_prev;
        p.ext_force = self.ext_force;
        p.ext_torque = self.ext_torque;
        p.contact_force = self.contact_force;
        p.contact_torque = self.contact_torque;
        p.hydro_accel = self.hydro_accel;
        p.hydro_alpha = self.hydro_alpha;
        p.update_geometry();
    }
}

/// The time-evolving state of a [`DemWorld`] (checkpoints).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemState {
    /// Particles in id order.
    pub particles: Vec<ParticleMotion>,
    /// Pair contact histories.
    pub pair_history: ContactHistory,
    /// Wall contact histories.
    pub wall_history: ContactHistory,
    /// Contact potential of the last evaluation, J/m.
    pub potential: f64,
    /// Whether the cached forces are current.
    pub forces_valid: bool,
    /// DEM clock, s.
    pub time: f64,
    /// DEM step counter.
    pub steps: u64,
}

/// Errors of the DEM.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemError {
    /// A parameter is out of range or inconsistent (message says which and why).
    #[error("invalid DEM parameter: {0}")]
    InvalidParameter(String),
    /// Two particles share an id.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A particle shape is not a valid polygon.
    #[error("bad particle shape: {0}")]
    Shape(#[from] GeometryError),
    /// A particle's centroid is outside the walled domain.
    #[error("particle {id} at ({x}, {y}) m is outside the domain")]
    OutsideDomain {
        /// Particle id.
        id: u64,
        /// x of the centroid, m.
        x: f64,
        /// y of the centroid, m.
        y: f64,
    },
    /// The state became NaN/infinite (time step too large for the stiffness?).
    #[error("particle {id} has a non-finite state at DEM step {step} (time step too large?)")]
    NonFinite {
        /// Particle id.
        id: u64,
        /// DEM step count.
        step: u64,
    },
}

/// Rectangular domain [min, max], m (the LBM domain, or the box of a DEM-only run).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower-left corner, m.
    pub min: Vec2,
    /// Upper-right corner, m.
    pub max: Vec2,
}

/// A side of the domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// y = min.y, solid below.
    Bottom,
    /// y = max.y, solid above.
    Top,
    /// x = min.x, solid to the left.
    Left,
    /// x = max.x, solid to the right.
    Right,
}

impl Side {
    /// All sides in the fixed accumulation order.
    pub const ALL: [Side; 4] = [Side::Bottom, Side::Top, Side::Left, Side::Right];

    /// A point on the wall line and the wall's outward normal (pointing into the domain).
    pub fn plane(self, d: &Domain) -> (Vec2, Vec2) {
        match self {
            Side::Bottom => (d.min, Vec2::new(0.0, 1.0)),
            Side::Top => (d.max, Vec2::new(0.0, -1.0)),
            Side::Left => (d.min, Vec2::new(1.0, 0.0)),
            Side::Right => (d.max, Vec2::new(-1.0, 0.0)),
        }
    }

    fn index(self) -> u64 {
        self as u64
    }
}

/// Which domain sides are solid half-plane walls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Walls {
    /// Wall at y = min.y.
    pub bottom: bool,
    /// Wall at y = max.y.
    pub top: bool,
    /// Wall at x = min.x.
    pub left: bool,
    /// Wall at x = max.x.
    pub right: bool,
}

impl Walls {
    /// All four sides walled.
    pub fn all() -> Self {
        Walls {
            bottom: true,
            top: true,
            left: true,
            right: true,
        }
    }

    /// No wall.
    pub fn none() -> Self {
        Walls::default()
    }

    /// Whether `side` is a wall.
    pub fn has(&self, side: Side) -> bool {
        match side {
            Side::Bottom => self.bottom,
            Side::Top => self.top,
            Side::Left => self.left,
            Side::Right => self.right,
        }
    }
}

/// Which pairs of opposite sides are periodic. A periodic side is no wall: a particle whose
/// centroid leaves through it re-enters through the opposite side (its position is wrapped
/// into [min, max) after every drift, see [`Periodic::wrap`]), and two particles interact
/// through the face by the shortest periodic image (a shift of ±L_x, ±L_y applied to the
/// partner with the larger id; the pair's force, potential and history are those of the
/// shifted geometry). A particle's box must be shorter than half the periodic length, so
/// the image of a pair is unique.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Periodic {
    /// Left and right sides periodic (period L_x = max.x − min.x).
    pub x: bool,
    /// Bottom and top sides periodic (period L_y = max.y − min.y).
    pub y: bool,
}

impl Periodic {
    /// Whether any side is periodic.
    pub fn any(&self) -> bool {
        self.x || self.y
    }

    /// The periods (L_x, L_y) of domain `d`, m; 0 along a non-periodic axis.
    pub fn lengths(&self, d: &Domain) -> Vec2 {
        Vec2::new(
            if self.x { d.max.x - d.min.x } else { 0.0 },
            if self.y { d.max.y - d.min.y } else { 0.0 },
        )
    }

    /// `x` wrapped into [min, max) along the periodic axes: x ± L once when it lies outside
    /// (a particle crosses at most one period per drift). The same arithmetic on every rank
    /// (only the owner wraps; ghosts copy its result). If x + L rounds onto max, min is
    /// taken (an error of one rounding).
    pub fn wrap(&self, d: &Domain, x: Vec2) -> Vec2 {
        let l = self.lengths(d);
        let one = |v: f64, lo: f64, hi: f64, l: f64| {
            if v < lo {
                let w = v + l;
                if w >= hi {
                    lo
                } else {
                    w
                }
            } else if v >= hi {
                let w = v - l;
                if w < lo {
                    lo
                } else {
                    w
                }
            } else {
                v
            }
        };
        Vec2::new(
            if self.x {
                one(x.x, d.min.x, d.max.x, l.x)
            } else {
                x.x
            },
            if self.y {
                one(x.y, d.min.y, d.max.y, l.y)
            } else {
                x.y
            },
        )
    }

    /// The shift −L round(r / L) (m, exact multiples of the periods) that takes the
    /// displacement `r` to its minimum image; 0 along a non-periodic axis.
    pub fn image_shift(&self, d: &Domain, r: Vec2) -> Vec2 {
        let l = self.lengths(d);
        let one = |v: f64, l: f64| if l > 0.0 { -(l * (v / l).round()) } else { 0.0 };
        Vec2::new(one(r.x, l.x), one(r.y, l.y))
    }

    /// The minimum image of the displacement `r` (m): r − L round(r / L) along the
    /// periodic axes.
    pub fn min_image(&self, d: &Domain, r: Vec2) -> Vec2 {
        let l = self.lengths(d);
        let one = |v: f64, l: f64| if l > 0.0 { v - l * (v / l).round() } else { v };
        Vec2::new(one(r.x, l.x), one(r.y, l.y))
    }
}

/// All settings of the DEM (built from the `[dem]` case section by
/// [`crate::dem::config::DemSection::settings`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DemSettings {
    /// Contact law and coefficients.
    pub contact: ContactParams,
    /// Gravitational acceleration, m/s².
    pub gravity: Vec2,
    /// Fluid density ρ_f for the buoyant weight (ρ_p − ρ_f) A_p g, kg/m³ (0: dry).
    pub fluid_density: f64,
    /// Domain box, m.
    pub domain: Domain,
    /// Solid sides.
    pub walls: Walls,
    /// Periodic sides (never walls; see [`Periodic`]).
    pub periodic: Periodic,
    /// Sub-cycles per outer step; `None` = automatic from [`critical_time_step`].
    pub n_sub: Option<usize>,
    /// Safety factor of the automatic time step (default 0.1).
    pub dt_safety: f64,
}

impl DemSettings {
    /// Settings with the given contact parameters and domain, no gravity, no walls, auto n_sub.
    pub fn new(contact: ContactParams, domain: Domain) -> Self {
        DemSettings {
            contact,
            gravity: Vec2::zeros(),
            fluid_density: 0.0,
            domain,
            walls: Walls::none(),
            periodic: Periodic::default(),
            n_sub: None,
            dt_safety: DEFAULT_SAFETY,
        }
    }

    /// Check ranges: k_n > 0, k_t ≥ 0, μ ≥ 0, 0 < e ≤ 1, ζ_t ≥ 0, ρ_f ≥ 0, max > min,
    /// 0 < safety ≤ 1.
    pub fn validate(&self) -> Result<(), DemError> {
        let c = &self.contact;
        let bad = |m: &str| Err(DemError::InvalidParameter(m.to_string()));
        if !(c.kn > 0.0 && c.kn.is_finite()) {
            return bad("dem.kn must be > 0 (N/m^3 for hertz, N/m^2 for linear, per unit depth)");
        }
        if !(c.kt >= 0.0 && c.kt.is_finite()) {
            return bad("dem.kt must be >= 0 (N/m^2 per unit depth)");
        }
        if !(c.mu >= 0.0 && c.mu.is_finite()) {
            return bad("dem.friction must be >= 0");
        }
        if !(c.restitution > 0.0 && c.restitution <= 1.0) {
            return bad("dem.restitution must be in (0, 1]");
        }
        if !(c.tangential_damping >= 0.0 && c.tangential_damping.is_finite()) {
            return bad("dem.tangential_damping must be >= 0 (damping ratio; 1 = critical)");
        }
        if self.fluid_density.is_nan() || self.fluid_density < 0.0 {
            return bad("fluid density must be >= 0 kg/m^3");
        }
        if !(self.domain.max.x > self.domain.min.x && self.domain.max.y > self.domain.min.y) {
            return bad("domain max must exceed min");
        }
        if !(self.dt_safety > 0.0 && self.dt_safety <= 1.0) {
            return bad("dem.dt_safety must be in (0, 1]");
        }
        if self.n_sub == Some(0) {
            return bad("dem.n_sub must be >= 1 or \"auto\"");
        }
        let (w, per) = (self.walls, self.periodic);
        if (per.x && (w.left || w.right)) || (per.y && (w.bottom || w.top)) {
            return bad("dem.walls: a periodic side cannot be a wall");
        }
        Ok(())
    }
}

/// Energy budget per unit depth, J/m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyBudget {
    /// Σ ½ m|V|² + ½ Iω².
    pub kinetic: f64,
    /// Σ over all contact regions of the potential on the region's branch (φ(A) when elastic;
    /// see [`ContactParams::normal_branch`]).
    pub contact: f64,
    /// −Σ (ρ_p − ρ_f) A_p g · x.
    pub gravity: f64,
}

impl EnergyBudget {
    /// kinetic + contact + gravity, J/m.
    pub fn total(&self) -> f64 {
        self.kinetic + self.contact + self.gravity
    }
}

/// One row of `particles.csv` (SI, per unit depth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Outer step index.
    pub step: u64,
    /// Time, s.
    pub time: f64,
    /// Particle id.
    pub id: u64,
    /// Centroid, m.
    pub pos: Vec2,
    /// Angle, rad.
    pub theta: f64,
    /// Velocity, m/s.
    pub vel: Vec2,
    /// Angular velocity, rad/s.
    pub omega: f64,
    /// Hydrodynamic (external) force per unit depth, N/m.
    pub force: Vec2,
    /// Hydrodynamic (external) torque per unit depth, N.
    pub torque: f64,
}

impl Snapshot {
    /// Header of `particles.csv`.
    pub const CSV_HEADER: &'static str = "step,time,id,x,y,theta,vx,vy,omega,fx,fy,torque";

    /// The row as CSV (no newline), full precision.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{:e},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            self.step,
            self.time,
            self.id,
            self.pos.x,
            self.pos.y,
            self.theta,
            self.vel.x,
            self.vel.y,
            self.omega,
            self.force.x,
            self.force.y,
            self.torque
        )
    }
}

/// Counters of the last force evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ContactStats {
    /// Candidate pairs from the broad phase.
    pub candidate_pairs: usize,
    /// Particle–particle overlap regions.
    pub pair_regions: usize,
    /// Particle–wall overlap regions.
    pub wall_regions: usize,
    /// Contacts at the Coulomb limit.
    pub sliding: usize,
}

/// The DEM state of one process: particles (owned and ghosts), walls, contact history.
#[derive(Debug, Clone)]
pub struct DemWorld {
    settings: DemSettings,
    store: ParticleStore,
    pair_history: ContactHistory,
    wall_history: ContactHistory,
    broad: BroadPhase,
    /// Candidate pairs of the last evaluation (storage indices, shift of the second, m).
    pairs: Vec<(usize, usize, Vec2)>,
    /// Reused buffers of [`DemWorld::compute_forces`].
    scratch: ForceScratch,
    potential: f64,
    forces_valid: bool,
    time: f64,
    steps: u64,
    stats: ContactStats,
    /// During [`DemWorld::advance_adaptive`]: the particles (storage index) that sub-cycle.
    mask: Option<Vec<bool>>,
    /// During [`DemWorld::advance_adaptive`]: the mobile particles under the mask (storage
    /// indices in id order), the only ones the kicks, drifts and checks visit.
    sel: Option<Vec<usize>>,
    /// During [`DemWorld::advance_adaptive`]: the separations at the step's start.
    separations: Option<Separations>,
}

#[derive(Clone, Copy, Debug)]
struct Accum {
    force: Vec2,
    torque: f64,
}

/// What [`DemWorld::activity_pairs`] found at the start of an outer step: which particles
/// sub-cycle, and how far apart the pairs that may touch were.
#[derive(Clone, Debug, Default)]
pub struct Activity {
    /// Per particle (storage index): it may touch something during the step.
    pub flags: Vec<bool>,
    /// Ids (a, b), a < b, of the pairs whose polygons came within 2·skin, in the broad
    /// phase's order.
    pub near: Vec<(u64, u64)>,
    /// Separation of each `near` pair at the start of the step, m (0 if overlapping; the
    /// smallest over periodic images).
    gaps: Vec<f64>,
    /// Lower bound of every other pair's separation, m (2·skin; 0 when unknown).
    far: f64,
}

impl From<Vec<bool>> for Activity {
    /// Flags alone: no separation known, every candidate pair is tested in full.
    fn from(flags: Vec<bool>) -> Self {
        Activity {
            flags,
            ..Default::default()
        }
    }
}

/// During the sub-cycles: what proves a candidate pair apart without the overlap clipping.
/// A vertex of particle i has moved at most d_i = |x_i − x_i⁰| + |θ_i − θ_i⁰| r_i since the
/// step's start (r_i its circumradius), so the separation of a pair is at least
/// g⁰ − d_a − d_b: when that is positive the polygons are disjoint and the clipping would
/// find no region. Skipping it changes no bit.
#[derive(Clone, Debug, Default)]
struct Separations {
    /// (pair ids, separation at the start), sorted by ids.
    gaps: Vec<((u64, u64), f64)>,
    far: f64,
    /// (x⁰, θ⁰) per storage index.
    start: Vec<(Vec2, f64)>,
}

/// Rounding allowance of the separation test, relative to the pair's circumradii (vertex
/// coordinates and the gap carry errors of order 1e-16 of the coordinates; this is far
/// above that and far below any contact scale).
const SEPARATION_SLACK: f64 = 1e-9;

impl Separations {
    /// Whether particles i and j (storage indices) are provably disjoint now.
    fn apart(&self, ps: &[Particle], i: usize, j: usize, settings: &DemSettings) -> bool {
        let (a, b) = (&ps[i], &ps[j]);
        let key = (a.id.min(b.id), a.id.max(b.id));
        let gap = match self.gaps.binary_search_by(|x| x.0.cmp(&key)) {
            Ok(k) => self.gaps[k].1,
            Err(_) => self.far,
        };
        let moved = |p: &Particle, k: usize| {
            let (x0, t0) = self.start[k];
            let d = settings.periodic.min_image(&settings.domain, p.pos - x0);
            d.norm() + (p.theta - t0).abs() * p.radius
        };
        gap - moved(a, i) - moved(b, j) > SEPARATION_SLACK * (a.radius + b.radius)
    }
}

/// Buffers of one force evaluation, kept for the next.
#[derive(Clone, Debug, Default)]
struct ForceScratch {
    acc: Vec<Accum>,
    order: Vec<usize>,
    boxes: Vec<crate::dem::Aabb>,
    ids: Vec<u64>,
    sizing: Vec<bool>,
    binned: Vec<usize>,
    overlap: OverlapScratch,
    regions: Vec<OverlapRegion>,
    region: RegionScratch,
    pairs_next: ContactHistory,
    walls_next: ContactHistory,
}

/// Buffers of [`contact_regions`]: the region matching and the states it makes (copied
/// into the new history), so a contact costs no allocation.
#[derive(Clone, Debug, Default)]
struct RegionScratch {
    used: Vec<bool>,
    matched: Vec<Option<usize>>,
    states: Vec<ContactState>,
}

impl DemWorld {
    /// An empty world; fails if the settings are out of range.
    pub fn new(settings: DemSettings) -> Result<Self, DemError> {
        settings.validate()?;
        Ok(DemWorld {
            settings,
            store: ParticleStore::new(),
            pair_history: ContactHistory::new(),
            wall_history: ContactHistory::new(),
            broad: BroadPhase::new(),
            pairs: Vec::new(),
            scratch: ForceScratch::default(),
            potential: 0.0,
            forces_valid: false,
            time: 0.0,
            steps: 0,
            stats: ContactStats::default(),
            mask: None,
            sel: None,
            separations: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &DemSettings {
        &self.settings
    }

    /// Make the sides of `periodic` periodic (see [`Periodic`]): their walls are removed,
    /// every particle's centroid is wrapped into the domain. Fails if a particle's box is
    /// not shorter than half a period. Invalidates the cached forces.
    pub fn set_periodic(&mut self, periodic: Periodic) -> Result<(), DemError> {
        let w = &mut self.settings.walls;
        if periodic.x {
            (w.left, w.right) = (false, false);
        }
        if periodic.y {
            (w.bottom, w.top) = (false, false);
        }
        self.settings.periodic = periodic;
        self.settings.validate()?;
        let (d, per) = (self.settings.domain, periodic);
        for p in self.store.as_mut_slice() {
            p.pos = per.wrap(&d, p.pos);
            p.update_geometry();
        }
        for p in self.store.as_slice() {
            self.check_periodic_size(p)?;
        }
        self.forces_valid = false;
        Ok(())
    }

    /// `x` (m) wrapped into the domain along the periodic axes ([`Periodic::wrap`]).
    pub fn wrap(&self, x: Vec2) -> Vec2 {
        self.settings.periodic.wrap(&self.settings.domain, x)
    }

    /// The shift taking a displacement `r` (m) to its minimum image
    /// ([`Periodic::image_shift`]).
    pub fn image_shift(&self, r: Vec2) -> Vec2 {
        self.settings.periodic.image_shift(&self.settings.domain, r)
    }

    /// The minimum image of a displacement `r` (m) ([`Periodic::min_image`]).
    pub fn min_image(&self, r: Vec2) -> Vec2 {
        self.settings.periodic.min_image(&self.settings.domain, r)
    }

    fn check_periodic_size(&self, p: &Particle) -> Result<(), DemError> {
        let l = self.settings.periodic.lengths(&self.settings.domain);
        let e = p.aabb.max - p.aabb.min;
        if (l.x > 0.0 && 2.0 * e.x >= l.x) || (l.y > 0.0 && 2.0 * e.y >= l.y) {
            return Err(DemError::InvalidParameter(format!(
                "particle {} ({:.3e} x {:.3e} m) is not shorter than half the periodic \
                 length ({:.3e}, {:.3e}) m",
                p.id, e.x, e.y, l.x, l.y
            )));
        }
        Ok(())
    }

    /// Add a particle (its id must be new). Invalidates the cached forces.
    pub fn add(&mut self, mut p: Particle) -> Result<(), DemError> {
        p.pos = self.wrap(p.pos);
        p.update_geometry();
        self.check_periodic_size(&p)?;
        self.store.insert(p)?;
        self.forces_valid = false;
        Ok(())
    }

    /// Convenience: add an owned particle of `shape` and density `density` (kg/m³) at `pos`
    /// (m), angle `theta` (rad), velocity `vel` (m/s), angular velocity `omega` (rad/s).
    #[allow(clippy::too_many_arguments)]
    pub fn add_polygon(
        &mut self,
        id: u64,
        shape: Arc<Polygon>,
        density: f64,
        pos: Vec2,
        theta: f64,
        vel: Vec2,
        omega: f64,
        fixed: bool,
    ) -> Result<(), DemError> {
        let p = Particle::new(id, shape, density, pos, theta)
            .with_velocity(vel, omega)
            .with_fixed(fixed);
        self.add(p)
    }

    /// Remove a particle (migration) with its contact history; returns it.
    pub fn remove(&mut self, id: u64) -> Option<Particle> {
        let p = self.store.remove(id)?;
        self.pair_history.retain(|(a, b)| a != id && b != id);
        self.wall_history.retain(|(a, _)| a != id);
        self.forces_valid = false;
        Some(p)
    }

    /// Remove a particle but keep every contact history entry (migration: the pairs of a
    /// particle that leaves may still involve particles owned here; call
    /// [`DemWorld::prune_history`] once the local set is complete). The cached forces of the
    /// particles that stay remain valid.
    pub fn detach(&mut self, id: u64) -> Option<Particle> {
        self.store.remove(id)
    }

    /// Insert a particle without invalidating the cached forces (migration and ghost
    /// copies: an owned particle brings its cached contact force with it, a ghost's cached
    /// force is never used).
    pub fn attach(&mut self, mut p: Particle) -> Result<(), DemError> {
        p.update_geometry();
        self.store.insert(p)?;
        Ok(())
    }

    /// Drop the history entries that no particle owned here takes part in.
    pub fn prune_history(&mut self) {
        let owned =
            |id: u64, store: &ParticleStore| store.get(id).is_some_and(|p| p.role == Role::Owned);
        let store = &self.store;
        self.pair_history
            .retain(|(a, b)| owned(a, store) || owned(b, store));
        self.wall_history.retain(|(a, _)| owned(a, store));
    }

    /// The history entries of particle `id`: (pairs it takes part in, its wall contacts).
    #[allow(clippy::type_complexity)]
    pub fn history_of(
        &self,
        id: u64,
    ) -> (
        Vec<((u64, u64), Vec<ContactState>)>,
        Vec<((u64, u64), Vec<ContactState>)>,
    ) {
        let pick = |h: &ContactHistory| {
            h.iter()
                .filter(|((a, b), _)| *a == id || *b == id)
                .map(|(k, s)| (k, s.to_vec()))
                .collect::<Vec<_>>()
        };
        (pick(&self.pair_history), pick(&self.wall_history))
    }

    /// Merge history entries brought by a migrating particle (see [`ContactHistory::merge`]).
    pub fn merge_history(
        &mut self,
        pairs: Vec<((u64, u64), Vec<ContactState>)>,
        walls: Vec<((u64, u64), Vec<ContactState>)>,
    ) {
        self.pair_history.merge(pairs);
        self.wall_history.merge(walls);
    }

    /// Fix the number of sub-cycles per outer step (the parallel layer fixes it from the
    /// whole particle set, so every rank sub-cycles alike whatever particles it holds).
    pub fn set_n_sub(&mut self, n: usize) {
        self.settings.n_sub = Some(n.max(1));
    }

    /// One outer step as [`DemWorld::advance`], calling `sync` after every drift (before the
    /// forces are evaluated at the new positions): the parallel layer refreshes the ghost
    /// copies there, so every pair force is computed from the owners' current states.
    pub fn advance_synced(
        &mut self,
        dt_outer: f64,
        sync: &mut dyn FnMut(&mut DemWorld),
    ) -> Result<usize, DemError> {
        self.store_previous_velocities_for(dt_outer);
        let n = self.n_sub_for(dt_outer);
        let dt = dt_outer / n as f64;
        for _ in 0..n {
            self.step_synced(dt, sync)?;
        }
        Ok(n)
    }

    /// Which particles (by storage index) may touch another particle or a wall within an
    /// outer step in which no vertex moves farther than `skin` m: those whose polygon comes
    /// within 2·skin of another's (exact separation, for the pairs whose boxes are that
    /// close), and mobile ones with a vertex within `skin` of a wall. The rule
    /// is symmetric in the pair and uses only the pair's own states, so every rank holding
    /// both particles flags them alike.
    pub fn activity(&mut self, skin: f64) -> Vec<bool> {
        self.activity_pairs(skin).flags
    }

    /// [`DemWorld::activity`] with the pairs that made particles active and their
    /// separations. A pair not listed cannot touch during the step, so the parallel layer
    /// sends a sub-cycling particle's states only to the owners of its listed partners,
    /// and [`DemWorld::advance_adaptive`] clips a pair only once it may have closed its gap.
    pub fn activity_pairs(&mut self, skin: f64) -> Activity {
        let n = self.store.len();
        let mut active = vec![false; n];
        let order: Vec<usize> = self.store.order_by_id().to_vec();
        let ps = self.store.as_slice();
        let walls = self.settings.walls;
        for (i, p) in ps.iter().enumerate() {
            if !p.is_mobile() {
                continue;
            }
            for side in Side::ALL {
                if walls.has(side) {
                    let (pt, nrm) = side.plane(&self.settings.domain);
                    let gap = p
                        .world_vertices
                        .iter()
                        .map(|v| (v - pt).dot(&nrm))
                        .fold(f64::INFINITY, f64::min);
                    if gap <= skin {
                        active[i] = true;
                    }
                }
            }
        }
        let grow = Vec2::new(skin, skin);
        let boxes: Vec<_> = ps
            .iter()
            .map(|p| crate::geometry::Aabb {
                min: p.aabb.min - grow,
                max: p.aabb.max + grow,
            })
            .collect();
        let ids: Vec<u64> = ps.iter().map(|p| p.id).collect();
        let sizing: Vec<bool> = ps.iter().map(|p| !p.fixed).collect();
        let keep = |i: usize, j: usize| !(ps[i].fixed && ps[j].fixed);
        let mut pairs = Vec::new();
        let mut near = Vec::new();
        let mut gaps = Vec::new();
        let lengths = self.settings.periodic.lengths(&self.settings.domain);
        self.broad
            .pairs_periodic(&boxes, &ids, &order, &sizing, lengths, keep, &mut pairs);
        for (i, j, shift) in pairs {
            let shifted: Vec<Vec2>;
            let vb = if shift == Vec2::zeros() {
                &ps[j].world_vertices
            } else {
                shifted = ps[j].world_vertices.iter().map(|v| v + shift).collect();
                &shifted
            };
            let gap = crate::geometry::polygon_gap(&ps[i].world_vertices, vb);
            if gap <= 2.0 * skin {
                active[i] = true;
                active[j] = true;
                let (a, b) = (ps[i].id, ps[j].id);
                near.push((a.min(b), a.max(b)));
                gaps.push(gap.max(0.0));
            }
        }
        Activity {
            flags: active,
            near,
            gaps,
            far: 2.0 * skin,
        }
    }

    /// One outer step with sub-cycling only where contacts are possible (the coupled runs'
    /// integrator): the mobile particles not flagged in `activity` (see
    /// [`DemWorld::activity_pairs`]; flags alone convert into it) cannot
    /// touch anything during the step, so their contact force is zero and one
    /// velocity-Verlet step of `dt_outer` integrates their constant force exactly as n_sub
    /// short ones would (up to rounding); the `active` ones take the n_sub sub-cycles of
    /// [`DemWorld::advance_synced`], with `sync` after every drift, their pair forces
    /// evaluated among active particles only. `participate = false` skips the sub-cycle
    /// loop on a process with nothing to sub-cycle (the clock still advances alike). With
    /// the separations of `activity`, a candidate pair is clipped only once its vertices
    /// may have closed the pair's gap (see `Separations`; the same bits).
    pub fn advance_adaptive(
        &mut self,
        dt_outer: f64,
        activity: Activity,
        participate: bool,
        sync: &mut dyn FnMut(&mut DemWorld),
    ) -> Result<usize, DemError> {
        let Activity {
            flags: active,
            near,
            gaps,
            far,
        } = activity;
        assert_eq!(active.len(), self.store.len(), "one flag per particle");
        self.store_previous_velocities_for(dt_outer);
        let n = self.n_sub_for(dt_outer);
        let dt = dt_outer / n as f64;
        if !self.forces_valid {
            self.compute_forces(0.0);
        }
        // Where every particle was when the separations were measured.
        let start: Vec<(Vec2, f64)> = self
            .store
            .as_slice()
            .iter()
            .map(|p| (p.pos, p.theta))
            .collect();
        // The particles that cannot touch anything: one step.
        self.sel = Some(self.mobile_where(&active, false));
        self.kick(0.5 * dt_outer);
        self.drift(dt_outer);
        self.kick(0.5 * dt_outer);
        self.sel = Some(self.mobile_where(&active, true));
        self.mask = Some(active);
        let mut sep: Vec<((u64, u64), f64)> = near.into_iter().zip(gaps).collect();
        sep.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
        sep.dedup_by_key(|x| x.0);
        self.separations = Some(Separations {
            gaps: sep,
            far,
            start,
        });
        let mut result = Ok(());
        for _ in 0..n {
            if participate {
                result = self.step_synced(dt, sync);
                if result.is_err() {
                    break;
                }
            } else {
                self.time += dt;
                self.steps += 1;
            }
        }
        self.mask = None;
        self.sel = None;
        self.separations = None;
        result.and_then(|()| self.check_finite()).map(|()| n)
    }

    /// The particle store.
    pub fn store(&self) -> &ParticleStore {
        &self.store
    }

    /// The particle store, mutable. After changing positions call [`Particle::update_geometry`];
    /// call [`DemWorld::invalidate_forces`] after changing states by hand.
    pub fn store_mut(&mut self) -> &mut ParticleStore {
        &mut self.store
    }

    /// Particle by id.
    pub fn particle(&self, id: u64) -> Option<&Particle> {
        self.store.get(id)
    }

    /// Particles in increasing id order.
    pub fn particles_by_id(&mut self) -> Vec<&Particle> {
        self.store.iter_by_id().collect()
    }

    /// Forget the forces of the last evaluation: the next step recomputes them first.
    pub fn invalidate_forces(&mut self) {
        self.forces_valid = false;
    }

    /// Set the external (hydrodynamic) force (N/m) and torque (N) per unit depth on a particle,
    /// held constant until set again. Returns false if the id is unknown.
    pub fn set_external(&mut self, id: u64, force: Vec2, torque: f64) -> bool {
        match self.store.get_mut(id) {
            Some(p) => {
                p.ext_force = force;
                p.ext_torque = torque;
                true
            }
            None => false,
        }
    }

    /// Everything that evolves in time (for checkpoints): each particle's motion, lagged
    /// velocities, inputs and cached forces, both contact histories, clock and counters.
    /// Shapes, masses and settings come from the case.
    pub fn export_state(&self) -> DemState {
        let mut particles: Vec<ParticleMotion> = self
            .store
            .as_slice()
            .iter()
            .map(ParticleMotion::of)
            .collect();
        particles.sort_by_key(|m| m.id);
        DemState {
            particles,
            pair_history: self.pair_history.clone(),
            wall_history: self.wall_history.clone(),
            potential: self.potential,
            forces_valid: self.forces_valid,
            time: self.time,
            steps: self.steps,
        }
    }

    /// Restore what [`DemWorld::export_state`] saved into a world built from the same case.
    pub fn import_state(&mut self, s: &DemState) -> Result<(), DemError> {
        if s.particles.len() != self.store.len() {
            return Err(DemError::InvalidParameter(format!(
                "checkpoint has {} particles, the case {}",
                s.particles.len(),
                self.store.len()
            )));
        }
        for m in &s.particles {
            let p = self.store.get_mut(m.id).ok_or_else(|| {
                DemError::InvalidParameter(format!(
                    "checkpoint particle {} is not in the case",
                    m.id
                ))
            })?;
            m.apply(p);
        }
        self.pair_history = s.pair_history.clone();
        self.wall_history = s.wall_history.clone();
        self.potential = s.potential;
        self.forces_valid = s.forces_valid;
        self.time = s.time;
        self.steps = s.steps;
        Ok(())
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// DEM steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Counters of the last force evaluation.
    pub fn stats(&self) -> ContactStats {
        self.stats
    }

    /// Pair contact history (checkpoints, migration).
    pub fn pair_history(&self) -> &ContactHistory {
        &self.pair_history
    }

    /// Wall contact history; keys `(id, WALL_KEY_BASE + side)`.
    pub fn wall_history(&self) -> &ContactHistory {
        &self.wall_history
    }

    /// Critical time step estimate of the mobile particles (for `polylbm check`).
    pub fn time_step_estimate(&self) -> Option<TimeStepEstimate> {
        critical_time_step(
            &self.settings.contact,
            self.store.as_slice(),
            self.settings.dt_safety,
            self.settings.gravity,
            self.settings.fluid_density,
        )
    }

    /// Sub-cycles per outer step of `dt_outer` s: the configured `n_sub`, or
    /// ⌈dt_outer / (safety · Δt_crit)⌉ when automatic (1 when nothing moves).
    pub fn n_sub_for(&self, dt_outer: f64) -> usize {
        match self.settings.n_sub {
            Some(n) => n,
            None => self.time_step_estimate().map_or(1, |e| e.n_sub(dt_outer)),
        }
    }

    /// Gravity (buoyant weight) force of a particle, N/m: (ρ_p − ρ_f) A_p g.
    pub fn gravity_force(&self, p: &Particle) -> Vec2 {
        self.settings.gravity * (p.mass - self.settings.fluid_density * p.area())
    }

    /// One outer (LBM) step of `dt_outer` s: copy V, ω into the lagged slots, then `n_sub`
    /// velocity-Verlet steps of dt_outer/n_sub with the external inputs held constant
    /// (paper, Fig. 3, DEM sub-cycling). Returns n_sub.
    pub fn advance(&mut self, dt_outer: f64) -> Result<usize, DemError> {
        self.advance_synced(dt_outer, &mut |_| {})
    }

    /// Copy the current V and ω of every particle into `vel_prev`/`omega_prev`, after
    /// setting the hydrodynamic acceleration of the coming outer step with the virtual mass
    /// (Schwarz, Kempe & Fröhlich 2015, J. Comput. Phys. 281, 591, applied to the
    /// hydrodynamic part only): a_h = (F_h + c_m a_h^{n−1})/(m + c_m), F_h the external load.
    /// A steady load gives a_h = F_h/m; the period-2 mode of the explicit coupling (a
    /// velocity error answered by the load one step late) is damped. Contacts and gravity
    /// act on the true mass, so resting contacts are not driven by a lagged term.
    /// `dt_outer` is unused by the rule and kept for the call sites' clarity.
    pub fn store_previous_velocities_for(&mut self, _dt_outer: f64) {
        for p in self.store.as_mut_slice() {
            if p.is_mobile() && (p.virtual_mass > 0.0 || p.virtual_inertia > 0.0) {
                let a = (p.ext_force + p.hydro_accel * p.virtual_mass) / (p.mass + p.virtual_mass);
                let al = (p.ext_torque + p.hydro_alpha * p.virtual_inertia)
                    / (p.inertia + p.virtual_inertia);
                p.hydro_accel = a;
                p.hydro_alpha = al;
                p.virtual_force = a * p.mass - p.ext_force;
                p.virtual_torque = al * p.inertia - p.ext_torque;
            } else {
                p.virtual_force = Vec2::zeros();
                p.virtual_torque = 0.0;
            }
        }
        self.store_previous_velocities();
    }

    /// Copy the current V and ω of every particle into `vel_prev`/`omega_prev`.
    pub fn store_previous_velocities(&mut self) {
        for p in self.store.as_mut_slice() {
            p.vel_prev = p.vel;
            p.omega_prev = p.omega;
        }
    }

    /// One velocity-Verlet step of `dt` s (kick, drift, forces, kick).
    pub fn step(&mut self, dt: f64) -> Result<(), DemError> {
        self.step_synced(dt, &mut |_| {})
    }

    /// [`DemWorld::step`] with `sync` called between the drift and the force evaluation.
    pub fn step_synced(
        &mut self,
        dt: f64,
        sync: &mut dyn FnMut(&mut DemWorld),
    ) -> Result<(), DemError> {
        if !self.forces_valid {
            self.compute_forces(0.0);
        }
        self.kick(0.5 * dt);
        self.drift(dt);
        sync(self);
        self.compute_forces(dt);
        self.kick(0.5 * dt);
        self.time += dt;
        self.steps += 1;
        self.check_finite()
    }

    /// Half kick: V += h F/m, ω += h M/I for the mobile particles, with the forces of the last
    /// evaluation (F = contact + external + buoyant weight).
    pub fn kick(&mut self, h: f64) {
        let g = self.settings.gravity;
        let rho_f = self.settings.fluid_density;
        let one = |p: &mut Particle| {
            let w = g * (p.mass - rho_f * p.area());
            let f = p.contact_force + p.ext_force + w + p.virtual_force;
            let m = p.contact_torque + p.ext_torque + p.virtual_torque;
            p.vel += f * (h / p.mass);
            p.omega += m * (h / p.inertia);
        };
        let ps = self.store.as_mut_slice();
        match self.sel.as_deref() {
            Some(idx) => idx.iter().for_each(|&i| one(&mut ps[i])),
            None => ps.iter_mut().filter(|p| p.is_mobile()).for_each(one),
        }
    }

    /// Drift: x += dt V, θ += dt ω for the mobile particles, x wrapped into the domain along
    /// periodic axes ([`Periodic::wrap`]); refresh world vertices and AABBs.
    pub fn drift(&mut self, dt: f64) {
        let (d, per) = (self.settings.domain, self.settings.periodic);
        let one = |p: &mut Particle| {
            p.pos += p.vel * dt;
            if per.any() {
                p.pos = per.wrap(&d, p.pos);
            }
            p.theta += p.omega * dt;
            p.update_geometry();
        };
        let ps = self.store.as_mut_slice();
        match self.sel.as_deref() {
            Some(idx) => idx.iter().for_each(|&i| one(&mut ps[i])),
            None => ps.iter_mut().filter(|p| p.is_mobile()).for_each(one),
        }
    }

    /// The mobile particles whose flag in `flags` is `want` (storage indices, id order).
    fn mobile_where(&mut self, flags: &[bool], want: bool) -> Vec<usize> {
        let mut idx = self.store.order_by_id().to_vec();
        let ps = self.store.as_slice();
        idx.retain(|&i| flags[i] == want && ps[i].is_mobile());
        idx
    }

    /// Every particle's state is finite (only the selected ones during the sub-cycles; the
    /// others are checked after them).
    fn check_finite(&self) -> Result<(), DemError> {
        let ps = self.store.as_slice();
        let bad = |p: &Particle| {
            !(p.pos.x.is_finite()
                && p.pos.y.is_finite()
                && p.theta.is_finite()
                && p.vel.x.is_finite()
                && p.vel.y.is_finite()
                && p.omega.is_finite())
        };
        let first = match self.sel.as_deref() {
            Some(idx) => idx.iter().map(|&i| &ps[i]).find(|p| bad(p)),
            None => ps.iter().find(|p| bad(p)),
        };
        match first {
            Some(p) => Err(DemError::NonFinite {
                id: p.id,
                step: self.steps,
            }),
            None => Ok(()),
        }
    }

    /// Contact forces at the current positions (paper, Fig. 3, S4–S6), stored in each
    /// particle's `contact_force`/`contact_torque`; `dt` (s) is the step over which the
    /// tangential displacement increment is taken (0 for a re-evaluation without slip).
    ///
    /// Order of accumulation per particle: walls (bottom, top, left, right), then partners in
    /// increasing id, each pair's regions in the order the geometry returns them.
    pub fn compute_forces(&mut self, dt: f64) {
        let n = self.store.len();
        // Scratch kept between calls: the sub-cycles call this hundreds of times per LBM
        // step for a few particles, where allocating these dominated.
        let mut sc = std::mem::take(&mut self.scratch);
        sc.acc.clear();
        sc.acc.resize(
            n,
            Accum {
                force: Vec2::zeros(),
                torque: 0.0,
            },
        );
        let acc = &mut sc.acc;
        let mut potential = 0.0;
        let mut stats = ContactStats::default();
        let cp = self.settings.contact;
        sc.order.clear();
        sc.order.extend_from_slice(self.store.order_by_id());
        let order = &sc.order;
        let ps = self.store.as_slice();

        // Walls.
        // The histories of this evaluation reuse the buffers of the one before last.
        let mut new_walls = std::mem::take(&mut sc.walls_next);
        new_walls.clear();
        let mut new_pairs = std::mem::take(&mut sc.pairs_next);
        new_pairs.clear();
        let walls = self.settings.walls;
        let mask = self.mask.as_deref();
        // Both loops look their histories up in increasing key order.
        let (mut wall_cursor, mut pair_cursor) = (0, 0);
        // During the sub-cycles only the selected (flagged, mobile) particles, in id order.
        for &i in self.sel.as_deref().unwrap_or(order) {
            let p = &ps[i];
            if !p.is_mobile() || mask.is_some_and(|m| !m[i]) {
                continue;
            }
            for side in Side::ALL {
                if !walls.has(side) {
                    continue;
                }
                let (pt, nrm) = side.plane(&self.settings.domain);
                let dist = (p.pos - pt).dot(&nrm);
                if dist > p.radius {
                    continue;
                }
                halfplane_overlaps_ccw_into(
                    &p.world_vertices,
                    pt,
                    nrm,
                    &mut sc.overlap,
                    &mut sc.regions,
                );
                let regions = &sc.regions;
                if regions.is_empty() {
                    continue;
                }
                let key = (p.id, WALL_KEY_BASE + side.index());
                let old =
                    self.remapped(self.wall_history.get_in_order(key, &mut wall_cursor), p.pos);
                let mut sink = |c: RegionContribution| {
                    acc[i].force += c.force_a;
                    acc[i].torque += c.torque_a;
                    potential += c.potential;
                    stats.wall_regions += 1;
                    stats.sliding += c.sliding as usize;
                };
                contact_regions(&cp, p, None, regions, &old, dt, &mut sink, &mut sc.region);
                new_walls.push_slice(key, &sc.region.states);
            }
        }

        // Particle pairs, sorted by (id_a, id_b).
        // Under a mask (adaptive sub-cycling) only the flagged particles can pair: only they
        // go into the cell list (the same pairs as filtering afterwards, in the same order;
        // the sub-steps of a few touching particles no longer bin every particle), and
        // the broad phase reads only their entries of the boxes, ids and sizing flags.
        sc.binned.clear();
        match mask {
            Some(m) => sc.binned.extend(order.iter().copied().filter(|&i| m[i])),
            None => sc.binned.extend_from_slice(order),
        }
        if mask.is_none() || sc.boxes.len() != n {
            sc.boxes.clear();
            sc.boxes.extend(ps.iter().map(|p| p.aabb));
            sc.ids.clear();
            sc.ids.extend(ps.iter().map(|p| p.id));
            sc.sizing.clear();
            sc.sizing.extend(ps.iter().map(|p| !p.fixed));
        } else {
            for &i in &sc.binned {
                sc.boxes[i] = ps[i].aabb;
                sc.ids[i] = ps[i].id;
                sc.sizing[i] = !ps[i].fixed;
            }
        }
        let keep = |i: usize, j: usize| {
            let (a, b) = (&ps[i], &ps[j]);
            !(a.fixed && b.fixed)
                && (a.role == Role::Owned || b.role == Role::Owned)
                && mask.map_or(true, |m| m[i] && m[j])
        };
        let lengths = self.settings.periodic.lengths(&self.settings.domain);
        self.broad.pairs_periodic(
            &sc.boxes,
            &sc.ids,
            &sc.binned,
            &sc.sizing,
            lengths,
            keep,
            &mut self.pairs,
        );
        stats.candidate_pairs = self.pairs.len();
        for &(i, j, shift) in &self.pairs {
            if self
                .separations
                .as_ref()
                .is_some_and(|s| s.apart(ps, i, j, &self.settings))
            {
                continue;
            }
            let a = &ps[i];
            // Through a periodic face: b's image next to a (the pair's geometry, force and
            // history are those of the shifted pair).
            let shifted;
            let b = if shift == Vec2::zeros() {
                &ps[j]
            } else {
                shifted = shifted_copy(&ps[j], shift);
                &shifted
            };
            polygon_overlaps_ccw_into(
                &a.world_vertices,
                &b.world_vertices,
                &mut sc.overlap,
                &mut sc.regions,
            );
            let regions = &sc.regions;
            if regions.is_empty() {
                continue;
            }
            let key = (a.id, b.id);
            let old = self.remapped(self.pair_history.get_in_order(key, &mut pair_cursor), a.pos);
            let mut fa = Vec2::zeros();
            let mut ta = 0.0;
            let mut fb = Vec2::zeros();
            let mut tb = 0.0;
            let mut sink = |c: RegionContribution| {
                fa += c.force_a;
                ta += c.torque_a;
                fb -= c.force_a;
                tb += c.torque_b;
                potential += c.potential;
                stats.pair_regions += 1;
                stats.sliding += c.sliding as usize;
            };
            contact_regions(
                &cp,
                a,
                Some(b),
                regions,
                &old,
                dt,
                &mut sink,
                &mut sc.region,
            );
            acc[i].force += fa;
            acc[i].torque += ta;
            acc[j].force += fb;
            acc[j].torque += tb;
            new_pairs.push_slice(key, &sc.region.states);
        }

        // Under a mask the others keep their cached force: zero, since they touch nothing
        // (a particle touching something at the end of a step is flagged in the next).
        let ps = self.store.as_mut_slice();
        let mut set = |i: usize| {
            ps[i].contact_force = sc.acc[i].force;
            ps[i].contact_torque = sc.acc[i].torque;
        };
        match mask {
            Some(_) => sc.binned.iter().for_each(|&i| set(i)),
            None => (0..n).for_each(set),
        }
        sc.pairs_next = std::mem::replace(&mut self.pair_history, new_pairs);
        sc.walls_next = std::mem::replace(&mut self.wall_history, new_walls);
        self.scratch = sc;
        self.potential = potential;
        self.stats = stats;
        self.forces_valid = true;
    }

    /// Energy budget at the current state (kinetic with the current velocities, contact
    /// potential of the last force evaluation, i.e. at the current positions after a step).
    /// With gravity along a periodic axis the gravity term jumps by (ρ_p − ρ_f) A_p |g| L
    /// when a centroid is wrapped (the potential is not periodic); kinetic and contact
    /// terms are unaffected.
    pub fn energy(&self) -> EnergyBudget {
        let mut e = EnergyBudget {
            contact: self.potential,
            ..Default::default()
        };
        let ps = self.store.as_slice();
        let mut idx: Vec<usize> = (0..ps.len()).collect();
        idx.sort_unstable_by_key(|&i| ps[i].id);
        for &i in &idx {
            let p = &ps[i];
            if p.role != Role::Owned || p.fixed {
                continue;
            }
            e.kinetic += p.kinetic_energy();
            e.gravity -= self.gravity_force(p).dot(&p.pos);
        }
        e
    }

    /// Total linear momentum of the owned mobile particles, kg/m · m/s.
    pub fn momentum(&self) -> Vec2 {
        let mut m = Vec2::zeros();
        for p in self.sorted_owned_mobile() {
            m += p.vel * p.mass;
        }
        m
    }

    /// Total angular momentum about the origin of the owned mobile particles (z), kg·m/s
    /// (per unit depth): Σ x_c × m V + I ω.
    pub fn angular_momentum(&self) -> f64 {
        let mut l = 0.0;
        for p in self.sorted_owned_mobile() {
            l += crate::dem::contact::cross(p.pos, p.vel * p.mass) + p.inertia * p.omega;
        }
        l
    }

    fn sorted_owned_mobile(&self) -> Vec<&Particle> {
        let mut v: Vec<&Particle> = self
            .store
            .as_slice()
            .iter()
            .filter(|p| p.is_mobile())
            .collect();
        v.sort_unstable_by_key(|p| p.id);
        v
    }

    /// One `particles.csv` row per owned particle, in increasing id, at outer step `step`.
    pub fn snapshot(&self, step: u64) -> Vec<Snapshot> {
        let mut v: Vec<Snapshot> = self
            .store
            .as_slice()
            .iter()
            .filter(|p| p.role == Role::Owned)
            .map(|p| Snapshot {
                step,
                time: self.time,
                id: p.id,
                pos: p.pos,
                theta: p.theta,
                vel: p.vel,
                omega: p.omega,
                force: p.ext_force,
                torque: p.ext_torque,
            })
            .collect();
        v.sort_unstable_by_key(|s| s.id);
        v
    }

    /// Error if an owned particle's centroid is outside the domain on a walled side.
    pub fn check_inside(&self) -> Result<(), DemError> {
        let d = &self.settings.domain;
        let w = &self.settings.walls;
        for p in self.store.as_slice() {
            let x = p.pos;
            let out = (w.left && x.x < d.min.x)
                || (w.right && x.x > d.max.x)
                || (w.bottom && x.y < d.min.y)
                || (w.top && x.y > d.max.y);
            if out {
                return Err(DemError::OutsideDomain {
                    id: p.id,
                    x: x.x,
                    y: x.y,
                });
            }
        }
        Ok(())
    }
}

impl DemWorld {
    /// The stored contact states `old` with their points moved to the periodic image
    /// nearest `center` (the centroid of the pair's lower-id particle): when that particle
    /// has been wrapped since the last evaluation, the pair's geometry moved by a period and
    /// the history must follow it to be matched. `old` itself without periodic sides.
    fn remapped<'a>(
        &self,
        old: &'a [ContactState],
        center: Vec2,
    ) -> std::borrow::Cow<'a, [ContactState]> {
        if !self.settings.periodic.any() || old.is_empty() {
            return std::borrow::Cow::Borrowed(old);
        }
        let mut v = old.to_vec();
        for s in &mut v {
            s.point = center + self.min_image(s.point - center);
        }
        std::borrow::Cow::Owned(v)
    }
}

/// A copy of `p` translated by `shift` m (its periodic image; position, vertices and box).
fn shifted_copy(p: &Particle, shift: Vec2) -> Particle {
    let mut q = p.clone();
    q.pos += shift;
    for v in &mut q.world_vertices {
        *v += shift;
    }
    q.aabb.min += shift;
    q.aabb.max += shift;
    q
}

/// Result of one contact region, passed to the accumulator.
struct RegionContribution {
    force_a: Vec2,
    torque_a: f64,
    torque_b: f64,
    potential: f64,
    sliding: bool,
}

/// Forces of the regions of one pair (b = `None`: a wall), with history matching, restitution
/// and friction. Calls `sink` per region in order and leaves the new contact states in
/// `sc.states`.
#[allow(clippy::too_many_arguments)]
fn contact_regions(
    cp: &ContactParams,
    a: &Particle,
    b: Option<&Particle>,
    regions: &[OverlapRegion],
    old: &[ContactState],
    dt: f64,
    sink: &mut dyn FnMut(RegionContribution),
    sc: &mut RegionScratch,
) {
    match_regions_into(
        old,
        regions.iter().map(|r| (r.contact_point, r.grad.norm())),
        &mut sc.used,
        &mut sc.matched,
    );
    let states = &mut sc.states;
    states.clear();
    for (r, &m) in regions.iter().zip(&sc.matched) {
        if r.area.is_nan() || r.area <= 0.0 {
            continue;
        }
        let prev = m.map(|k| old[k]);
        let area_max_old = prev.map_or(0.0, |s| s.area_max);
        let (dphi, pot, area_max) = cp.normal_branch(r.area, area_max_old);
        let nf = region_force(r, dphi, pot, a.pos, b.map(|b| b.pos));
        let mut force_a = nf.force_a;
        let mut torque_a = nf.torque_a;
        let mut torque_b = nf.torque_b;
        let mut spring = Vec2::zeros();
        let mut sliding = false;
        if cp.mu > 0.0 && cp.kt > 0.0 && nf.magnitude > 0.0 {
            let va = a.point_velocity(nf.point);
            let vb = b.map_or(Vec2::zeros(), |b| b.point_velocity(nf.point));
            let old_spring = prev.map_or(Vec2::zeros(), |s| s.spring);
            // Dashpot of the tangential spring, critical for ζ_t = 1 on the effective mass of
            // the contact point along the tangent (module doc of `friction`).
            let t = Vec2::new(-nf.normal.y, nf.normal.x);
            let inv = |p: &Particle| {
                (!p.fixed).then(|| inverse_point_mass(p.mass, p.inertia, p.pos, nf.point, t))
            };
            let m_t = tangential_mass(inv(a), b.and_then(inv));
            let ct = tangential_dashpot(cp.tangential_damping, cp.kt, m_t);
            let tf = tangential_update_damped(
                old_spring,
                nf.normal,
                va - vb,
                dt,
                cp.kt,
                ct,
                cp.mu * nf.magnitude,
            );
            let (ft, sl) = (tf.total, tf.sliding);
            spring = tf.spring;
            sliding = sl;
            force_a += ft;
            torque_a += torque_of(ft, nf.point, a.pos);
            if let Some(b) = b {
                torque_b += torque_of(-ft, nf.point, b.pos);
            }
        }
        sink(RegionContribution {
            force_a,
            torque_a,
            torque_b,
            potential: nf.potential,
            sliding,
        });
        states.push(ContactState {
            point: nf.point,
            width: r.grad.norm(),
            area: r.area,
            spring,
            area_max,
            sliding,
        });
    }
}
