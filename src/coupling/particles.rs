//! The particle half of the coupling loop (paper Fig. 3, S3–S9): DEM sub-cycles with the
//! hydrodynamic load of the last IBM step held constant, markers moved with the rigid
//! bodies, direct (or multi-direct) forcing against the fluid, and the hydrodynamic force
//! and torque on every particle.
//!
//! Parallel scheme: each particle is owned by the rank whose slab holds its centroid; the
//! ranks its stencils, cells or contacts reach hold ghost copies
//! ([`crate::parallel::particles`]). Each marker's force is computed by exactly one rank
//! (the one owning the row of its cell, "home") and sent to the particle's owner, which
//! sums it per particle in marker order; the inside-fluid row sums likewise, in row order.
//! So the loads — and therefore everything else — do not depend on the decomposition.

use std::collections::{BTreeMap, HashMap};

use mpi::topology::SimpleCommunicator;

use crate::config::{Case, Derived};
use crate::dem::{self, DemWorld};
use crate::geometry::{Marker, Vec2};
use crate::ibm::{
    particle_loads, DeltaKernel, Grid, HydroLoad, LatticeScales, MarkerSet, MultiDirectForcing,
    Rows, Slab, WindowFields,
};
use crate::lbm::RowSpans;
use crate::parallel::particles::{all_gather_bytes, ExchangeError, ParticleExchange, SlabBounds};
use crate::parallel::{self, Decomposition};

/// Errors of the particle coupling.
#[derive(Debug, thiserror::Error)]
pub enum ParticleError {
    /// The particle set-up is impossible (names the key or particle).
    #[error("{0}")]
    Setup(String),
    /// The DEM failed (e.g. a non-finite state).
    #[error(transparent)]
    Dem(#[from] dem::DemError),
    /// The IBM was called inconsistently (a bug or a too-narrow halo).
    #[error(transparent)]
    Ibm(#[from] crate::ibm::IbmError),
    /// The particle exchange between ranks failed.
    #[error(transparent)]
    Exchange(#[from] ExchangeError),
    /// A particle's stencils reached a row that was swept before the forcing as out of
    /// every particle's reach: it moved farther in one step than the ghost skin.
    #[error(
        "a particle reached lattice row {row}, swept before the forcing as out of reach: it \
         moved farther in one step than the ghost skin {skin:.3e} m (particles faster than \
         the lattice allows?)"
    )]
    OutOfReach {
        /// Global row.
        row: usize,
        /// Skin of the step, m.
        skin: f64,
    },
}

/// Build the DEM world of a case: domain [0, lx] × [0, ly], walls on the non-periodic sides
/// unless `[dem] walls` says otherwise, periodic sides where the lattice is periodic
/// (never walls: a particle leaving through one re-enters through the other, see
/// [`dem::Periodic`]), buoyancy with the fluid density. Rejects particles outside the
/// domain (beyond a wall) and particles that overlap at the start.
pub fn build_world(case: &Case) -> Result<DemWorld, ParticleError> {
    let section = case.dem.clone().ok_or_else(|| {
        ParticleError::Setup("case key `dem`: missing (needed with [[particles]])".into())
    })?;
    let mut section = section;
    if case.fluid.enabled && section.fluid_density == 0.0 {
        section.fluid_density = case.fluid.rho;
    }
    let domain = dem::Domain {
        min: Vec2::new(0.0, 0.0),
        max: Vec2::new(case.domain.lx, case.domain.ly),
    };
    let world =
        dem::config::build_world(&section, &case.particles, domain).map_err(|e| match e {
            dem::DemError::InvalidParameter(m) => {
                ParticleError::Setup(format!("case key `dem`: {m}"))
            }
            dem::DemError::Shape(g) => {
                ParticleError::Setup(format!("case key `particles`: bad shape: {g}"))
            }
            other => ParticleError::Setup(format!("case key `particles`: {other}")),
        })?;
    let mut world = world;
    let periodic = dem::Periodic {
        x: case.boundary.left_is_periodic(),
        y: case.boundary.bottom_is_periodic(),
    };
    if periodic.any() {
        world
            .set_periodic(periodic)
            .map_err(|e| ParticleError::Setup(format!("case key `particles`: {e}")))?;
    }
    check_placement(&world, case)?;
    Ok(world)
}

/// Every vertex inside the domain (a periodic side may be crossed), and no two particles
/// overlapping at the start (through a periodic face too).
fn check_placement(world: &DemWorld, case: &Case) -> Result<(), ParticleError> {
    let ps = world.store().as_slice();
    let (lx, ly) = (case.domain.lx, case.domain.ly);
    let per = world.settings().periodic;
    for p in ps {
        if let Some(v) = p
            .world_vertices
            .iter()
            .find(|v| (!per.x && (v.x < 0.0 || v.x > lx)) || (!per.y && (v.y < 0.0 || v.y > ly)))
        {
            return Err(ParticleError::Setup(format!(
                "case key `particles`: particle {} reaches outside the domain at ({:.6e}, {:.6e}) m",
                p.id, v.x, v.y
            )));
        }
    }
    for (i, a) in ps.iter().enumerate() {
        for b in &ps[i + 1..] {
            // b's image nearest a (b itself without periodic sides).
            let shift = world.image_shift(b.pos - a.pos);
            let bv: Vec<Vec2> = b.world_vertices.iter().map(|v| v + shift).collect();
            let bb = crate::dem::Aabb {
                min: b.aabb.min + shift,
                max: b.aabb.max + shift,
            };
            if a.aabb.overlaps(&bb)
                && !crate::geometry::polygon_overlaps(&a.world_vertices, &bv).is_empty()
            {
                let (lo, hi) = (a.id.min(b.id), a.id.max(b.id));
                return Err(ParticleError::Setup(format!(
                    "case key `particles`: particles {lo} and {hi} overlap at the start"
                )));
            }
        }
    }
    Ok(())
}

/// Particles coupled to the fluid through the immersed boundary method, distributed over
/// the ranks (see [`crate::parallel::particles`]): each rank holds the particles it owns
/// and ghost copies of those its slab, its IBM stencils or its owned particles' contacts
/// reach.
pub struct ParticleCoupling {
    /// The DEM of this rank: owned particles and ghosts.
    pub world: DemWorld,
    exchange: ParticleExchange,
    /// The world as built from the case, every particle (restarts start from it).
    template: DemWorld,
    /// Body-frame markers of every particle.
    body_markers: HashMap<u64, Vec<Marker>>,
    /// Ids of all particles of the case, increasing.
    all_ids: Vec<u64>,
    /// Ids held here (owned and ghosts), increasing.
    local_ids: Vec<u64>,
    kernel: DeltaKernel,
    iterations: usize,
    internal_fluid: bool,
    scales: LatticeScales,
    h: f64,
    dt: f64,
    halo: usize,
    grid: Grid,
    markers: MarkerSet,
    mdf: MultiDirectForcing,
    win_ux: Vec<f64>,
    win_uy: Vec<f64>,
    win_rho: Vec<f64>,
    /// DEM sub-steps of the last outer step.
    pub n_sub: usize,
    /// Fluid momentum inside each owned particle at the last IBM step (lattice units):
    /// [∫u_x dA, ∫u_y dA, ∫(r − x_c) × u dA]; travels with a migrating particle.
    inside_prev: BTreeMap<u64, Vec<f64>>,
    /// IBM partner ranks of this step (see `ibm_partners`).
    partners: Vec<usize>,
    /// Inside-fluid row sums per destination rank, from `force_field_into` to
    /// `exchange_loads`.
    pending_inside: Option<Vec<Vec<f64>>>,
    /// Home marker forces of this step for `set_loads`, formed at the end of the forcing.
    pending_forces: Option<HomeLoads>,
    /// Which particles sub-cycle this step, from `begin_dem` to `finish_dem`.
    pending_dem: Option<(crate::dem::Activity, bool)>,
}

/// Body-frame markers moved inward by `r` (m) after Breugem (2012) (`ibm.retraction`, see
/// [`crate::ibm::retract_polygon_markers`]), with the arc lengths s_b of the retracted
/// outline (half the distances to the two neighbours); unchanged when r = 0.
fn retract(shape: &crate::geometry::Polygon, markers: Vec<Marker>, r: f64) -> Vec<Marker> {
    if r == 0.0 {
        return markers;
    }
    let verts: Vec<[f64; 2]> = shape.vertices().iter().map(|v| [v.x, v.y]).collect();
    let pos: Vec<[f64; 2]> = markers
        .iter()
        .map(|m| [m.body_pos.x, m.body_pos.y])
        .collect();
    let moved = crate::ibm::retract_polygon_markers(&verts, &pos, r);
    let arc = crate::ibm::closed_curve_arc_lengths(&moved);
    moved
        .iter()
        .zip(arc)
        .map(|(p, s)| Marker {
            body_pos: Vec2::new(p[0], p[1]),
            arc_len: s,
        })
        .collect()
}

/// Tag of the marker-force / inside-sum messages between IBM partners.
const TAG_LOADS: i32 = 811;
/// Words of a routed marker force: particle id, marker index, F_x, F_y.
const FORCE_WORDS: usize = 4;
/// Words of a routed inside-momentum row sum: particle id, row, m_x, m_y, l.
const ROW_WORDS: usize = 5;

/// `look(id)`, or the value remembered in `last` when `id` is the id looked up last: the
/// loops over marker forces meet each particle's markers in a row, one lookup each.
/// Per-marker forces of the owned particles and the packed words per IBM partner
/// ([`ParticleCoupling::home_loads`]).
type HomeLoads = (Vec<[f64; 2]>, Vec<Vec<f64>>);

/// Index of rank `q` among the (sorted) IBM partners.
fn partner_slot(q: usize, partners: &[usize]) -> usize {
    partners
        .binary_search(&q)
        .unwrap_or_else(|_| panic!("IBM loads for rank {q}, not an IBM partner (a bug)"))
}

fn same_as_last(
    last: &mut Option<(u64, usize)>,
    id: u64,
    look: impl FnOnce(u64) -> usize,
) -> usize {
    match *last {
        Some((i, v)) if i == id => v,
        _ => {
            let v = look(id);
            *last = Some((id, v));
            v
        }
    }
}

impl ParticleCoupling {
    /// Set up the coupling of a case's particles to its lattice; `world` holds every
    /// particle (as [`build_world`] makes it). Keeps the particles rank `rank` of `size`
    /// owns; the ghosts come with the first [`ParticleCoupling::begin_dem`].
    pub fn new(
        case: &Case,
        derived: &Derived,
        mut world: DemWorld,
        rank: usize,
        size: usize,
    ) -> Result<Self, ParticleError> {
        let mut all_ids: Vec<u64> = world.store().as_slice().iter().map(|p| p.id).collect();
        all_ids.sort_unstable();
        let h = derived.h;
        let body_markers = all_ids
            .iter()
            .map(|id| {
                let p = world.particle(*id).expect("id from the store");
                let m = match case.ibm.markers_per_edge {
                    Some(k) => p.shape.markers_per_edge(k),
                    None => p.shape.markers(case.ibm.marker_spacing * h),
                };
                (*id, retract(&p.shape, m, case.ibm.retraction * h))
            })
            .collect();
        // Virtual mass (see `Ibm::virtual_mass`): from the convex hull of each free particle.
        let c_v = case.ibm.virtual_mass;
        for p in world.store_mut().as_mut_slice() {
            if p.fixed {
                continue;
            }
            let (a, j) = hull_moments(p.shape.vertices());
            p.virtual_mass = c_v * case.fluid.rho * a;
            p.virtual_inertia = c_v * case.fluid.rho * j;
        }
        // Every rank sub-cycles alike: n_sub from the whole particle set.
        let n_sub = world.n_sub_for(derived.dt);
        world.set_n_sub(n_sub);
        let kernel = case.ibm.kernel;
        let halo = kernel.halo_rows();
        let grid = Grid {
            nx: derived.nx,
            ny: derived.ny,
            periodic_x: case.boundary.left_is_periodic(),
            periodic_y: case.boundary.bottom_is_periodic(),
        };
        // A rank reads particles whose markers' stencils touch its own rows (support rows
        // beyond the slab) and whose cells it sums inside: two more rows for rounding.
        let reach = (halo + 2) as f64 * h;
        let mut exchange = ParticleExchange::new(
            &world,
            SlabBounds::from_rows(derived.ny, size, h),
            rank,
            reach,
            h,
        );
        let template = world.clone();
        exchange.claim(&mut world);
        let mut pc = Self {
            world,
            exchange,
            template,
            body_markers,
            all_ids,
            local_ids: Vec::new(),
            kernel,
            iterations: case.ibm.iterations,
            internal_fluid: case.ibm.internal_fluid,
            scales: LatticeScales {
                h,
                dt: derived.dt,
                rho_f: case.fluid.rho,
            },
            h,
            dt: derived.dt,
            halo,
            grid,
            markers: MarkerSet::default(),
            mdf: {
                // Touching particles: limit the forcing gain where stencils of markers
                // crowd (see `MultiDirectForcing::set_gain_limit`).
                let mut m = MultiDirectForcing::new();
                m.set_gain_limit(true);
                m
            },
            win_ux: Vec::new(),
            win_uy: Vec::new(),
            win_rho: Vec::new(),
            n_sub: 0,
            inside_prev: BTreeMap::new(),
            pending_inside: None,
            pending_forces: None,
            pending_dem: None,
            partners: Vec::new(),
        };
        pc.refresh_local_ids();
        Ok(pc)
    }

    fn refresh_local_ids(&mut self) {
        self.local_ids.clear();
        self.local_ids
            .extend(self.world.store().as_slice().iter().map(|p| p.id));
        self.local_ids.sort_unstable();
    }

    fn is_owned(&self, id: u64) -> bool {
        self.world
            .particle(id)
            .is_some_and(|p| p.role == crate::dem::Role::Owned)
    }

    /// Number of particles of the case.
    pub fn particle_count(&self) -> usize {
        self.all_ids.len()
    }

    /// Number of markers of all particles.
    pub fn marker_count(&self) -> usize {
        self.body_markers.values().map(Vec::len).sum()
    }

    /// Ghost copies held by this rank.
    pub fn ghost_count(&self) -> usize {
        self.exchange.ghost_count()
    }

    /// S3–S8, first half: migrate and refresh the ghosts, and find which particles
    /// sub-cycle; [`finish_dem`](Self::finish_dem) then advances the DEM over one LBM step
    /// with the last hydrodynamic loads held fixed (the owned particles' external force
    /// and torque). From here to the end of the step the particles held here are those
    /// that can reach this rank's rows
    /// ([`cells_maybe_needed`](Self::cells_maybe_needed)). Collective.
    pub fn begin_dem(&mut self, comm: &SimpleCommunicator) -> Result<(), ParticleError> {
        self.exchange
            .select(comm, &mut self.world, &mut self.inside_prev, self.dt)?;
        // Sub-cycle only the particles that may touch something within this step (the
        // others' contact force is zero, so one step integrates them).
        let activity = self.world.activity_pairs(self.exchange.skin());
        let participate =
            self.exchange
                .begin_substeps(comm, &self.world, &activity.flags, &activity.near);
        tracing::debug!(
            "DEM: {} of {} local particles sub-cycle (skin {:.3e} m)",
            activity.flags.iter().filter(|a| **a).count(),
            activity.flags.len(),
            self.exchange.skin()
        );
        self.pending_dem = Some((activity, participate));
        Ok(())
    }

    /// S3–S8, second half (after [`begin_dem`](Self::begin_dem)): the sub-cycles, the
    /// ghosts updated after every drift, then the final ghost states, waiting for which
    /// `idle()` does other work. Collective.
    pub fn finish_dem(
        &mut self,
        comm: &SimpleCommunicator,
        idle: &mut dyn FnMut() -> bool,
    ) -> Result<(), ParticleError> {
        let (activity, participate) = self
            .pending_dem
            .take()
            .expect("begin_dem() must come first");
        let ex = &mut self.exchange;
        self.n_sub = self
            .world
            .advance_adaptive(self.dt, activity, participate, &mut |w| {
                ex.update_active_ghosts(comm, w)
            })?;
        self.exchange.update_ghosts(comm, &mut self.world, idle);
        self.refresh_local_ids();
        Ok(())
    }

    /// Between [`begin_dem`](Self::begin_dem) and the end of the step: the cells of
    /// [`cells_needed`](Self::cells_needed) whatever the sub-cycles do — every held
    /// particle's box widened by skin + h before the stencil reach. Every particle that can
    /// reach this rank's rows is held here and no vertex moves farther than the skin in one
    /// step (checked at the next selection), so the moved particles' cells lie inside
    /// these ([`check_within_reach`](Self::check_within_reach)): the rows outside can be
    /// swept, and ρ and u* of these cells computed, before the DEM has finished.
    pub fn cells_maybe_needed(&self, decomp: &Decomposition, out: &mut RowSpans) {
        self.cells_within(decomp, self.exchange.skin() + self.h, out);
    }

    /// After the DEM: a cell of `near` (this step's [`cells_needed`](Self::cells_needed))
    /// outside `maybe` (this step's [`cells_maybe_needed`](Self::cells_maybe_needed)) means
    /// a particle outran the skin: an error, before anything of this step is written.
    pub fn check_within_reach(
        &self,
        decomp: &Decomposition,
        near: &RowSpans,
        maybe: &RowSpans,
    ) -> Result<(), ParticleError> {
        match near.first_row_outside(maybe) {
            Some(y) => Err(ParticleError::OutOfReach {
                row: decomp.y0 + y,
                skin: self.exchange.skin(),
            }),
            None => Ok(()),
        }
    }

    /// The cells of the own rows (rows from the slab's first row, global columns) whose ρ
    /// and u* the forcing of this step reads and where its force field may be non-zero:
    /// the box of every particle held here, widened by the stencil reach. A stencil of
    /// another rank that reads one of these cells belongs to a particle held here too (see
    /// [`crate::parallel::particles`]), so the window halos are covered.
    pub fn cells_needed(&self, decomp: &Decomposition, out: &mut RowSpans) {
        self.cells_within(decomp, 0.0, out);
    }

    /// [`cells_needed`](Self::cells_needed) with every box widened by `grow` m first.
    fn cells_within(&self, decomp: &Decomposition, grow: f64, out: &mut RowSpans) {
        out.begin();
        let (y0, y1) = (decomp.y0, decomp.y0 + decomp.ny);
        let g = Vec2::new(grow, grow);
        for p in self.world.store().as_slice() {
            let b = crate::dem::Aabb {
                min: p.aabb.min - g,
                max: p.aabb.max + g,
            };
            // Across a periodic side the box's image covers the cells on the other side.
            for (lo, hi, x0, x1) in self.reach_cells(&b) {
                let (a, b) = (lo.max(y0), (hi + 1).min(y1));
                if a < b {
                    out.add_box(a - y0, b - y0, x0, x1);
                }
            }
        }
        out.finish(decomp.ny);
    }

    /// The lattice cells within the stencil reach of box `b` (m), per periodic image:
    /// (first row, last row, first column, end column), global rows and columns. The rows
    /// of [`cells_needed`](Self::cells_needed) and [`ibm_partners`](Self::ibm_partners).
    /// A marker lies in its particle's box (the box of this step's positions) and its
    /// stencil reaches support/2 ≤ halo cells beyond it; one more cell covers rounding.
    /// (The ghost regions use a wider reach, halo + 2 cells plus the skin, so every rank
    /// these cells lie on holds the particle.)
    fn reach_cells(&self, b: &crate::dem::Aabb) -> Vec<(usize, usize, usize, usize)> {
        let pad = (self.halo + 1) as f64;
        let (nx, ny) = (self.grid.nx as f64, self.grid.ny as f64);
        self.images(b, pad * self.h)
            .into_iter()
            .filter_map(|(_, b)| {
                let lo = (b.min.y / self.h - pad).floor().max(0.0);
                let hi = (b.max.y / self.h + pad).ceil().min(ny - 1.0);
                let x0 = (b.min.x / self.h - pad).floor().max(0.0);
                let x1 = (b.max.x / self.h + pad).ceil().min(nx);
                (lo <= hi && x0 < x1).then_some((
                    lo as usize,
                    hi as usize,
                    x0 as usize,
                    x1 as usize,
                ))
            })
            .collect()
    }

    /// The ranks this rank exchanges IBM data with this step (increasing, not itself):
    /// rank q is a partner when some particle held here has its box widened by the
    /// stencil reach (the rows of [`cells_needed`](Self::cells_needed), through periodic
    /// faces too) over rows of both ranks. Only partners read each other's window rows,
    /// and marker forces and inside sums go from a row's rank to the particle's owner,
    /// both such ranks. The relation is symmetric: a rank whose rows that widened box
    /// covers holds the particle (its ghost region is its slab ± the same reach ± a skin
    /// ≥ h), so it finds this rank through the same particle. Ranks away from every
    /// particle have no partners and never wait for the IBM of others.
    fn ibm_partners(&self, decomp: &Decomposition) -> Vec<usize> {
        let me = decomp.rank;
        let mut is = vec![false; decomp.size];
        let mut ranks: Vec<usize> = Vec::new();
        for p in self.world.store().as_slice() {
            ranks.clear();
            for (lo, hi, _, _) in self.reach_cells(&p.aabb) {
                ranks.extend(decomp.owner_of_row(lo)..=decomp.owner_of_row(hi));
            }
            if ranks.contains(&me) {
                for &r in &ranks {
                    is[r] = true;
                }
            }
        }
        is[me] = false;
        (0..decomp.size).filter(|&r| is[r]).collect()
    }

    /// The periodic images (shift, shifted box) of box `b` (m) that, widened by `pad` m,
    /// meet the lattice [0, nx h) × [0, ny h): `b` itself first, then its shifts by
    /// (k_x n_x h, k_y n_y h), k ∈ {−1, 0, 1}, along the periodic axes (a particle
    /// straddling a periodic face reads and forces the cells on both sides; the DEM keeps
    /// its centroid in the lattice).
    fn images(&self, b: &crate::dem::Aabb, pad: f64) -> Vec<(Vec2, crate::dem::Aabb)> {
        let len = Vec2::new(self.grid.nx as f64 * self.h, self.grid.ny as f64 * self.h);
        let ks = |periodic: bool| {
            if periodic {
                vec![0.0, -1.0, 1.0]
            } else {
                vec![0.0]
            }
        };
        let mut out = Vec::with_capacity(1);
        for ky in ks(self.grid.periodic_y) {
            for kx in ks(self.grid.periodic_x) {
                let s = Vec2::new(kx * len.x, ky * len.y);
                let i = crate::dem::Aabb {
                    min: b.min + s,
                    max: b.max + s,
                };
                let meets = i.min.x - pad < len.x
                    && i.max.x + pad > 0.0
                    && i.min.y - pad < len.y
                    && i.max.y + pad > 0.0;
                if (kx == 0.0 && ky == 0.0) || meets {
                    out.push((s, i));
                }
            }
        }
        out
    }

    /// Add to `near` the pairs of `parts` whose boxes overlap through a periodic face, with
    /// the shift of the partner's nearest image (m): among the particles whose box comes
    /// within the largest box size of a periodic face, all pairs are tested.
    fn near_through_faces(&self, parts: &[&crate::dem::Particle], near: &mut [Vec<(usize, Vec2)>]) {
        let per = self.world.settings().periodic;
        if !per.any() {
            return;
        }
        let d = self.world.settings().domain;
        let e = parts.iter().fold(0.0_f64, |m, p| {
            m.max(p.aabb.max.x - p.aabb.min.x)
                .max(p.aabb.max.y - p.aabb.min.y)
        });
        let at_face: Vec<usize> = (0..parts.len())
            .filter(|&k| {
                let b = &parts[k].aabb;
                (per.x && (b.min.x < d.min.x + e || b.max.x > d.max.x - e))
                    || (per.y && (b.min.y < d.min.y + e || b.max.y > d.max.y - e))
            })
            .collect();
        for (k, &a) in at_face.iter().enumerate() {
            for &b in &at_face[k + 1..] {
                let (pa, pb) = (parts[a], parts[b]);
                let shift = self.world.image_shift(pb.pos - pa.pos);
                if shift == Vec2::zeros() {
                    continue;
                }
                let moved = crate::dem::Aabb {
                    min: pb.aabb.min + shift,
                    max: pb.aabb.max + shift,
                };
                if pa.aabb.overlaps(&moved) {
                    near[a].push((b, shift));
                    near[b].push((a, -shift));
                }
            }
        }
    }

    /// Follow a new row split of the lattice (same ranks): the particles whose centroid
    /// now lies in another rank's slab move there at the next
    /// [`begin_dem`](Self::begin_dem). Call between LBM steps, on every rank.
    pub fn set_decomposition(&mut self, decomp: &Decomposition) {
        self.exchange.set_slabs(SlabBounds::of(decomp, self.h));
    }

    /// Relative cost of each own row (index from the slab's first row) for the row
    /// balance: 1 per lattice cell plus `weight` per cell of
    /// [`cells_needed`](Self::cells_needed) (the IBM and inside-sum work near particles).
    pub fn row_costs(&self, decomp: &Decomposition, weight: f64, near: &mut RowSpans) -> Vec<f64> {
        self.cells_needed(decomp, near);
        let nx = self.grid.nx as f64;
        (0..decomp.ny)
            .map(|y| {
                let c: usize = near.row(y).iter().map(|(a, b)| b - a).sum();
                nx + weight * c as f64
            })
            .collect()
    }

    /// Markers at the particles' current positions (lattice units), in id order.
    fn rebuild_markers(&mut self) -> Result<(), ParticleError> {
        self.markers.clear();
        let (h, dt) = (self.h, self.dt);
        let mut pos = Vec::new();
        let mut arc = Vec::new();
        let parts: Vec<&crate::dem::Particle> = self
            .local_ids
            .iter()
            .map(|id| self.world.particle(*id).expect("id from the store"))
            .collect();
        // Particles whose boxes overlap (sort and sweep along x): only they can cover each
        // other's markers. Each partner with the shift (m) of its periodic image (0 but
        // through a periodic face).
        let mut near: Vec<Vec<(usize, Vec2)>> = vec![Vec::new(); parts.len()];
        let mut by_x: Vec<usize> = (0..parts.len()).collect();
        by_x.sort_by(|&a, &b| {
            parts[a]
                .aabb
                .min
                .x
                .partial_cmp(&parts[b].aabb.min.x)
                .expect("finite boxes")
                .then(a.cmp(&b))
        });
        for (k, &a) in by_x.iter().enumerate() {
            for &b in &by_x[k + 1..] {
                if parts[b].aabb.min.x > parts[a].aabb.max.x {
                    break;
                }
                if parts[a].aabb.overlaps(&parts[b].aabb) {
                    near[a].push((b, Vec2::zeros()));
                    near[b].push((a, Vec2::zeros()));
                }
            }
        }
        self.near_through_faces(&parts, &mut near);
        for (k, id) in self.local_ids.iter().enumerate() {
            let bm = &self.body_markers[id];
            let p = parts[k];
            let (s, c) = p.theta.sin_cos();
            pos.clear();
            arc.clear();
            for m in bm {
                let w = p.pos
                    + Vec2::new(
                        c * m.body_pos.x - s * m.body_pos.y,
                        s * m.body_pos.x + c * m.body_pos.y,
                    );
                pos.push([w.x / h, w.y / h]);
                // A marker inside another particle (touching or overlapping pairs) would force
                // the fluid there towards a velocity that solid does not have; it is switched
                // off (zero arc length) while it is inside, keeping the marker order.
                let covered = near[k].iter().any(|&(o, shift)| {
                    let (q, w) = (parts[o], w - shift);
                    q.aabb.contains(w) && q.shape.contains_world(w, q.pos, q.theta)
                });
                arc.push(if covered { 0.0 } else { m.arc_len / h });
            }
            self.markers.push_rigid_particle(
                *id,
                [p.pos.x / h, p.pos.y / h],
                [p.vel.x * dt / h, p.vel.y * dt / h],
                p.omega * dt,
                &pos,
                &arc,
            )?;
        }
        Ok(())
    }

    /// The IBM window arrays (ρ, u_x, u_y; own rows of `decomp` plus `halo` rows on each
    /// side, row-major) sized for `decomp`, with the number of rows before the own rows: the
    /// caller writes the pre-forcing ρ and u* of the cells of
    /// [`cells_needed`](Self::cells_needed) into the own rows (e.g.
    /// [`super::fluid::FluidSlab::fields_into`]) before
    /// [`force_field_into`](Self::force_field_into);
    /// the other cells are never read.
    pub fn windows_mut(
        &mut self,
        decomp: &Decomposition,
    ) -> (usize, crate::lbm::macroscopic::FieldsMut<'_>) {
        let nwin = (decomp.ny + 2 * self.halo) * self.grid.nx;
        for w in [&mut self.win_rho, &mut self.win_ux, &mut self.win_uy] {
            w.resize(nwin, f64::NAN);
        }
        (
            self.halo,
            (&mut self.win_rho, &mut self.win_ux, &mut self.win_uy),
        )
    }

    /// S9, first half: immersed-boundary forcing from the pre-forcing ρ and u* of the own
    /// rows in the windows ([`windows_mut`](Self::windows_mut)). The force density of the
    /// own rows (fx, fy, row-major, lattice units) for the collision goes to `out`; the
    /// marker forces and inside-fluid sums are kept for
    /// [`exchange_loads`](Self::exchange_loads), which must follow before the next step
    /// (the rows with force may be swept in between: the loads read neither the
    /// populations nor `out`). `out` holds the buffers of the forcing itself, lent to the
    /// caller until the next call, which takes them back: pass them back unchanged (only
    /// the cells the forcing spread to are cleared then, not the whole slab), or zeroed
    /// everywhere with `zeroed` (as the sweep leaves them,
    /// [`super::fluid::FluidSlab::clear_force`]: then nothing is cleared); buffers of
    /// another size (e.g. empty) start from fresh zeros either way. Only the IBM
    /// partner ranks take part (see `ibm_partners`); while waiting
    /// for them, `idle()` does other work (returning false when there is none left).
    /// Collective among the partners.
    pub fn force_field_into(
        &mut self,
        world: &SimpleCommunicator,
        decomp: &Decomposition,
        out: &mut (Vec<f64>, Vec<f64>),
        zeroed: bool,
        idle: &mut dyn FnMut() -> bool,
    ) -> Result<(), ParticleError> {
        match zeroed {
            true => self.mdf.restore_zeroed_force_field(std::mem::take(out)),
            false => self.mdf.restore_force_field(std::mem::take(out)),
        }
        self.rebuild_markers()?;
        let nx = self.grid.nx;
        let halo = self.halo;
        let nwin = (decomp.ny + 2 * halo) * nx;
        assert_eq!(self.win_rho.len(), nwin, "windows_mut() must come first");
        self.partners = self.ibm_partners(decomp);
        let partners = &self.partners;
        parallel::exchange_window_rows(
            world,
            decomp,
            nx,
            halo,
            &mut [
                &mut self.win_ux[..],
                &mut self.win_uy[..],
                &mut self.win_rho[..],
            ],
            partners,
            idle,
        );
        let slab = Slab::new(self.grid, Rows::new(decomp.y0 as isize, decomp.ny), halo);
        let fw = WindowFields {
            ux: &self.win_ux,
            uy: &self.win_uy,
            rho: &self.win_rho,
        };
        self.mdf.begin(slab, self.kernel, &self.markers, fw)?;
        self.mdf
            .run_fixed::<crate::ibm::IbmError>(fw, self.iterations, |dux, duy| {
                parallel::exchange_window_rows(
                    world,
                    decomp,
                    nx,
                    halo,
                    &mut [dux, duy],
                    partners,
                    idle,
                );
                Ok(())
            })?;
        // The force field is zero outside the cells spread to (within `near`).
        *out = self.mdf.take_force_field();
        let me = mpi::traits::Communicator::rank(world) as usize;
        let starts = self.marker_starts();
        self.pending_forces = Some(self.home_loads(me, &starts));
        self.pending_inside = if self.internal_fluid {
            Some(self.inside_momentum(decomp, (&out.0, &out.1)))
        } else {
            None
        };
        Ok(())
    }

    /// S9, second half: send the marker forces and inside-fluid sums of this step to the
    /// owners, whose particles' hydrodynamic loads become their external force and torque
    /// for the next DEM sub-cycles (`idle()` works while waiting). Collective among the
    /// IBM partners.
    pub fn exchange_loads(
        &mut self,
        world: &SimpleCommunicator,
        idle: &mut dyn FnMut() -> bool,
    ) -> Result<(), ParticleError> {
        let inside = self.pending_inside.take();
        self.set_loads(world, inside, idle)
    }

    /// Where each particle's markers start in the marker set, by id.
    fn marker_starts(&self) -> HashMap<u64, usize> {
        self.markers
            .particles()
            .iter()
            .map(|pm| (pm.id, pm.markers.start))
            .collect()
    }

    /// This rank's home marker forces, sorted for [`set_loads`](Self::set_loads): those of
    /// particles owned here at their marker index (the rest zero), the others packed per
    /// IBM partner as [number of words, (id, index, F_x, F_y)…]. Formed at the end of
    /// the forcing, while its per-marker arrays are in cache: formed in `set_loads`, after
    /// the sweep of the forced rows, the walk over the plan's entries missed the cache at
    /// every entry (half of that function's time, profiled).
    fn home_loads(&self, me: usize, starts: &HashMap<u64, usize>) -> HomeLoads {
        let mut forces = vec![[0.0f64; 2]; self.markers.len()];
        let mut send: Vec<Vec<f64>> = vec![vec![0.0]; self.partners.len()];
        // Home forces come grouped by particle (marker order): one owner and one start
        // lookup per particle.
        let (mut last, mut last_start) = (None, None);
        for hf in self.mdf.home_forces() {
            let owner = same_as_last(&mut last, hf.particle, |id| self.owner_of(id));
            if owner == me {
                let start = same_as_last(&mut last_start, hf.particle, |id| starts[&id]);
                forces[start + hf.index as usize] = hf.force;
            } else {
                send[partner_slot(owner, &self.partners)].extend_from_slice(&[
                    hf.particle as f64,
                    hf.index as f64,
                    hf.force[0],
                    hf.force[1],
                ]);
            }
        }
        for o in &mut send {
            o[0] = (o.len() - 1) as f64;
        }
        (forces, send)
    }

    /// Owner rank of a particle held here (since the last selection).
    fn owner_of(&self, id: u64) -> usize {
        self.exchange.owner_of_id(id).expect("id held here")
    }

    /// Fluid momentum inside every owned particle, Σ_cells φ_c u_c and
    /// Σ_cells φ_c (x_c − X_p) × u_c (lattice units), with φ_c the exact fraction of cell c
    /// covered by the polygon (so the sum changes smoothly as the particle moves), all
    /// cells of the particle's box from one pass over its edges
    /// ([`crate::geometry::cell_areas`]).
    ///
    /// u_c is the velocity of this step *with* the IBM force, u* + f/(2ρ) (Guo's velocity,
    /// `force` = this step's force field of the own rows), not the pre-forcing u*. With u*
    /// the sum of step n holds the inside part of the force of step n − 1 while the marker
    /// sum holds that of step n: for a force alternating from step to step the internal term
    /// then adds to the marker reaction instead of cancelling part of it, and a period-2
    /// rotation mode grew (DKT disks, trailing particle: ω flipping ±4 rad/s every step at
    /// t ≈ 0.5 s; with u* + f/(2ρ) |ω| stays below 0.01 rad/s there).
    /// Each row's sum is formed by the rank owning the row, left to right; returned per
    /// destination (the particle's owner), which [`ParticleCoupling::set_loads`] sends and
    /// adds in global row order: the result does not depend on the decomposition.
    fn inside_momentum(
        &mut self,
        decomp: &Decomposition,
        force: (&[f64], &[f64]),
    ) -> Vec<Vec<f64>> {
        let (h, nx) = (self.h, self.grid.nx);
        let (y0, y1) = (decomp.y0, decomp.y0 + decomp.ny);
        let mut out: Vec<Vec<f64>> = vec![Vec::new(); decomp.size];
        let mut lat: Vec<Vec2> = Vec::new();
        let mut phi: Vec<f64> = Vec::new();
        let (mut rxs, mut vel) = (Vec::new(), Vec::new());
        for id in &self.local_ids {
            let p = self.world.particle(*id).expect("id from the store");
            let dest = self.owner_of(*id);
            // Across a periodic side, the image of the particle holds the cells there
            // (each lattice cell lies in one image: particles are shorter than half a period).
            for (shift, b) in self.images(&p.aabb, 0.0) {
                // The outline in lattice units (cell (i, j) is [i, i+1] × [j, j+1]), CCW.
                lat.clear();
                lat.extend(p.world_vertices.iter().map(|v| (v + shift) / h));
                if crate::geometry::shoelace_area(&lat) < 0.0 {
                    lat.reverse();
                }
                let xc = (p.pos + shift) / h;
                let (lo, hi) = (b.min / h, b.max / h);
                let (i0, i1) = (
                    (lo.x.floor().max(0.0)) as usize,
                    (hi.x.floor() as usize).min(nx - 1),
                );
                // Rows from the own rows' first up to the box's top: the areas of a row
                // do not depend on where the block starts (see `cell_areas`), so every
                // rank gets the same bits for the rows it owns.
                let (j0, jtop) = (
                    (lo.y.floor().max(0.0) as usize).max(y0),
                    hi.y.floor() as usize + 1,
                );
                let j1 = jtop.min(y1);
                if j0 >= j1 || i0 > i1 {
                    continue;
                }
                let ncols = i1 + 1 - i0;
                phi.resize(ncols * (jtop - j0), 0.0);
                crate::geometry::cell_areas(&lat, i0 as f64, j0 as f64, ncols, jtop - j0, &mut phi);
                // r_x per column (the same bits as forming it per cell).
                rxs.clear();
                rxs.extend((i0..=i1).map(|i| i as f64 + 0.5 - xc.x));
                for j in j0..j1 {
                    let c = (j - y0) * nx + i0;
                    let (cw, cols) = (c + self.halo * nx, c..c + ncols);
                    let [mx, my, l] = crate::ibm::inside_row_sums(
                        &phi[(j - j0) * ncols..(j - j0 + 1) * ncols],
                        &self.win_rho[cw..],
                        (&self.win_ux[cw..], &self.win_uy[cw..]),
                        (&force.0[cols.clone()], &force.1[cols]),
                        (&rxs, j as f64 + 0.5 - xc.y),
                        &mut vel,
                    );
                    out[dest].extend_from_slice(&[*id as f64, j as f64, mx, my, l]);
                }
            }
        }
        out
    }

    /// Route every marker's force from its home rank to its particle's owner and sum per
    /// particle in marker order there; add the internal-fluid term, the lagged time
    /// derivative of the fluid momentum inside each particle,
    /// F_int = ρ_f d/dt ∫_{V_p} u dV and T_int = ρ_f d/dt ∫_{V_p} (r − x_c) × u dV
    /// (Uhlmann 2005, J. Comput. Phys. 209, Eq. 10–11 with the integral kept instead of its
    /// rigid-body approximation, as Kempe & Fröhlich 2012, J. Comput. Phys. 231, 3663, do:
    /// it does not feed the particle's own acceleration back on itself, so density ratios
    /// near 1 stay stable). The load becomes the owned particle's external force and
    /// torque. Collective.
    fn set_loads(
        &mut self,
        world: &SimpleCommunicator,
        inside_rows: Option<Vec<Vec<f64>>>,
        idle: &mut dyn FnMut() -> bool,
    ) -> Result<(), ParticleError> {
        // One exchange for both: per IBM partner [number of marker-force words, marker
        // forces (id, index, F_x, F_y)…, inside row sums (id, row, m_x, m_y, l)…]. What
        // stays on this rank is not packed: its forces go straight to their place and its
        // row sums into the list (packing and copying them was most of this function).
        let me = mpi::traits::Communicator::rank(world) as usize;
        let starts = self.marker_starts();
        let (mut forces, mut send) = match self.pending_forces.take() {
            Some(p) => p,
            None => self.home_loads(me, &starts),
        };
        let has_inside = inside_rows.is_some();
        let mut rows_in: Vec<f64> = Vec::new();
        if let Some(mut rows) = inside_rows {
            rows_in = std::mem::take(&mut rows[me]);
            for (q, r) in rows.into_iter().enumerate() {
                if !r.is_empty() {
                    send[partner_slot(q, &self.partners)].extend_from_slice(&r);
                }
            }
        }
        // Only IBM partners share particles with this rank (see `ibm_partners`).
        let got = parallel::exchange_with(world, &self.partners, &send, TAG_LOADS, idle);
        // Placement by marker index and sorting of the row sums below make the order of
        // the parts irrelevant.
        let mut last = None;
        for part in &got {
            let nf = part[0] as usize;
            for q in part[1..1 + nf].chunks_exact(FORCE_WORDS) {
                let start = same_as_last(&mut last, q[0] as u64, |id| starts[&id]);
                forces[start + q[1] as usize] = [q[2], q[3]];
            }
            rows_in.extend_from_slice(&part[1 + nf..]);
        }
        let inside = has_inside.then(|| {
            // Sum by (particle, row): the same order whatever the decomposition. The rows
            // of one rank come in that order already; only parts from several need a sort.
            let mut rows: Vec<&[f64]> = rows_in.chunks_exact(ROW_WORDS).collect();
            let key = |r: &[f64]| (r[0], r[1]);
            if !rows.windows(2).all(|w| key(w[0]) <= key(w[1])) {
                rows.sort_by(|a, b| key(a).partial_cmp(&key(b)).expect("finite keys"));
            }
            let mut sums: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
            for r in rows {
                let o = sums.entry(r[0] as u64).or_default();
                o[0] += r[2];
                o[1] += r[3];
                o[2] += r[4];
            }
            sums
        });
        let lat = particle_loads(&self.markers, &forces)?;
        let ids = self.local_ids.clone();
        for (id, l) in ids.iter().zip(lat) {
            if !self.is_owned(*id) {
                continue;
            }
            let p = self.world.particle(*id).expect("id held here");
            let mut load = HydroLoad {
                force: [
                    self.scales.force_per_depth(l.force[0]),
                    self.scales.force_per_depth(l.force[1]),
                ],
                torque: self.scales.torque_per_depth(l.torque),
            };
            if let Some(now) = inside.as_ref() {
                let n = now.get(id).copied().unwrap_or_default();
                if let (Some(b), false) = (self.inside_prev.get(id), p.fixed) {
                    // Lattice: ρ = 1, Δt = 1, so d/dt ∫u dA is the difference of the sums.
                    load.force[0] += self.scales.force_per_depth(n[0] - b[0]);
                    load.force[1] += self.scales.force_per_depth(n[1] - b[1]);
                    load.torque += self.scales.torque_per_depth(n[2] - b[2]);
                }
                self.inside_prev.insert(*id, n.to_vec());
            }
            self.world
                .set_external(*id, Vec2::new(load.force[0], load.force[1]), load.torque);
        }
        Ok(())
    }

    /// Rows of `particles.csv` (id order; SI; fx, fy, torque = the hydrodynamic load per
    /// unit depth of the last IBM step) on rank 0, `None` elsewhere. Collective.
    pub fn csv_rows(&self, comm: &SimpleCommunicator) -> Option<Vec<crate::io::ParticleRow>> {
        let mut local = Vec::new();
        for id in &self.local_ids {
            let p = self.world.particle(*id).expect("id held here");
            if p.role != crate::dem::Role::Owned {
                continue;
            }
            local.extend_from_slice(&[
                p.id as f64,
                p.pos.x,
                p.pos.y,
                p.theta,
                p.vel.x,
                p.vel.y,
                p.omega,
                p.ext_force.x,
                p.ext_force.y,
                p.ext_torque,
            ]);
        }
        let all = parallel::gather_rows_to_root(comm, &local)?;
        let mut rows: Vec<crate::io::ParticleRow> = all
            .chunks_exact(10)
            .map(|r| crate::io::ParticleRow {
                id: r[0] as u64,
                x: r[1],
                y: r[2],
                theta: r[3],
                vx: r[4],
                vy: r[5],
                omega: r[6],
                fx: r[7],
                fy: r[8],
                torque: r[9],
            })
            .collect();
        rows.sort_by_key(|r| r.id);
        Some(rows)
    }

    /// Polygons for the field snapshots: (ids, offsets, vertices) in id order, world
    /// metres, on every rank. Collective.
    pub fn polygons(&self, comm: &SimpleCommunicator) -> (Vec<u64>, Vec<u64>, Vec<f64>) {
        let mut local = Vec::new();
        for id in &self.local_ids {
            let p = self.world.particle(*id).expect("id held here");
            if p.role != crate::dem::Role::Owned {
                continue;
            }
            local.push(p.id as f64);
            local.push(p.world_vertices.len() as f64);
            for v in &p.world_vertices {
                local.push(v.x);
                local.push(v.y);
            }
        }
        let all = parallel::all_gather_f64(comm, &local);
        let mut polys: Vec<(u64, &[f64])> = Vec::new();
        let mut k = 0;
        while k < all.len() {
            let n = all[k + 1] as usize;
            polys.push((all[k] as u64, &all[k + 2..k + 2 + 2 * n]));
            k += 2 + 2 * n;
        }
        polys.sort_by_key(|p| p.0);
        let mut offsets = vec![0u64];
        let mut verts = Vec::new();
        let mut ids = Vec::new();
        for (id, v) in polys {
            ids.push(id);
            verts.extend_from_slice(v);
            offsets.push((verts.len() / 2) as u64);
        }
        (ids, offsets, verts)
    }

    /// Particle outlines in world metres (id order), on every rank. Collective.
    pub fn outlines(&self, comm: &SimpleCommunicator) -> Vec<Vec<[f64; 2]>> {
        let (_, offsets, verts) = self.polygons(comm);
        offsets
            .windows(2)
            .map(|w| {
                (w[0] as usize..w[1] as usize)
                    .map(|k| [verts[2 * k], verts[2 * k + 1]])
                    .collect()
            })
            .collect()
    }

    /// The first guard violation over all ranks (a particle outside the domain, or an
    /// overlap beyond `limits.max_overlap`), the same on every rank: (what, likely cause).
    /// Collective.
    pub fn guard(&self, comm: &SimpleCommunicator, case: &Case) -> Option<(String, String)> {
        let local = super::run::guard_hit(&self.world, case);
        let enc = local.map(|g| g.encode()).unwrap_or_default();
        let all = parallel::all_gather_f64(comm, &enc);
        all.chunks_exact(super::run::GuardHit::WORDS)
            .map(super::run::GuardHit::decode)
            .min_by(|a, b| a.key().cmp(&b.key()))
            .map(|g| g.describe(case))
    }
}

/// The time-evolving state of the particle coupling (checkpoints): the DEM state, the
/// hydrodynamic loads of the last IBM step and the lagged inside-momentum sums.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CouplingState {
    /// DEM motion, contact histories, clock.
    pub dem: dem::DemState,
    /// Loads of the last IBM step (id order), SI per unit depth.
    pub loads: Vec<HydroLoad>,
    /// Inside-momentum sums of the last IBM step (lattice units, id order).
    pub inside_prev: Option<Vec<[f64; 3]>>,
    /// DEM sub-steps of the last outer step.
    pub n_sub: usize,
}

/// The part of the state one rank holds (its owned particles and their histories).
#[derive(serde::Serialize, serde::Deserialize)]
struct LocalState {
    dem: dem::DemState,
    inside_prev: Vec<(u64, Vec<f64>)>,
}

impl ParticleCoupling {
    /// Everything needed to continue bit for bit (see [`CouplingState`]), gathered from the
    /// owners, on every rank. Collective.
    pub fn export_state(&self, comm: &SimpleCommunicator) -> CouplingState {
        let mut dem = self.world.export_state();
        dem.particles.retain(|m| self.is_owned(m.id));
        let local = LocalState {
            dem,
            inside_prev: self
                .inside_prev
                .iter()
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
        };
        let bytes = serde_json::to_vec(&local).expect("the particle state serialises");
        let parts: Vec<LocalState> = all_gather_bytes(comm, &bytes)
            .iter()
            .map(|b| serde_json::from_slice(b).expect("a state this program wrote"))
            .collect();
        let first = &parts[0].dem;
        let mut dem = dem::DemState {
            particles: Vec::new(),
            pair_history: Default::default(),
            wall_history: Default::default(),
            // The contact potential is a per-rank diagnostic (pairs across slabs count on
            // both owners); it is recomputed at the next force evaluation.
            potential: 0.0,
            forces_valid: first.forces_valid,
            time: first.time,
            steps: first.steps,
        };
        let mut inside: BTreeMap<u64, [f64; 3]> = BTreeMap::new();
        for part in parts {
            dem.particles.extend(part.dem.particles);
            dem.pair_history
                .merge(part.dem.pair_history.iter().map(|(k, s)| (k, s.to_vec())));
            dem.wall_history
                .merge(part.dem.wall_history.iter().map(|(k, s)| (k, s.to_vec())));
            for (id, v) in part.inside_prev {
                inside.insert(id, [v[0], v[1], v[2]]);
            }
        }
        dem.particles.sort_by_key(|m| m.id);
        let loads = dem
            .particles
            .iter()
            .map(|m| HydroLoad {
                force: [m.ext_force.x, m.ext_force.y],
                torque: m.ext_torque,
            })
            .collect();
        let inside_prev = (inside.len() == self.all_ids.len())
            .then(|| self.all_ids.iter().map(|id| inside[id]).collect());
        CouplingState {
            dem,
            loads,
            inside_prev,
            n_sub: self.n_sub,
        }
    }

    /// Restore a state saved by [`ParticleCoupling::export_state`] for the same case (every
    /// rank reads the whole state and keeps what it owns).
    pub fn import_state(&mut self, s: &CouplingState) -> Result<(), ParticleError> {
        if s.loads.len() != self.all_ids.len() {
            return Err(ParticleError::Setup(format!(
                "checkpoint has loads for {} particles, the case has {}",
                s.loads.len(),
                self.all_ids.len()
            )));
        }
        let mut world = self.template.clone();
        world.import_state(&s.dem)?;
        for (m, l) in s.dem.particles.iter().zip(&s.loads) {
            world.set_external(m.id, Vec2::new(l.force[0], l.force[1]), l.torque);
        }
        self.exchange.claim(&mut world);
        self.world = world;
        self.inside_prev.clear();
        if let Some(v) = &s.inside_prev {
            for (id, x) in self.all_ids.iter().zip(v) {
                if self.is_owned(*id) {
                    self.inside_prev.insert(*id, x.to_vec());
                }
            }
        }
        self.n_sub = s.n_sub;
        self.refresh_local_ids();
        Ok(())
    }
}

/// Area and polar second moment about the body-frame origin (the particle's centroid) of
/// the convex hull of `vertices` (m², m⁴ per unit depth): the solid plus the fluid held in
/// its concave notches.
pub fn hull_moments(vertices: &[Vec2]) -> (f64, f64) {
    let mut pts: Vec<Vec2> = vertices.to_vec();
    pts.sort_by(|a, b| {
        (a.x, a.y)
            .partial_cmp(&(b.x, b.y))
            .expect("finite vertices")
    });
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut hull: Vec<Vec2> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    let (mut a, mut j) = (0.0, 0.0);
    for k in 0..hull.len() {
        let (p, q) = (hull[k], hull[(k + 1) % hull.len()]);
        let c = p.x * q.y - q.x * p.y;
        a += 0.5 * c;
        j += c * (p.x * p.x + p.x * q.x + q.x * q.x + p.y * p.y + p.y * q.y + q.y * q.y) / 12.0;
    }
    (a, j)
}

/// Rows of `particles.csv` for the particles `ids` (in that order), SI; fx, fy, torque from
/// `loads` (parallel to `ids`), zero without.
pub fn particle_rows(
    world: &DemWorld,
    ids: &[u64],
    loads: Option<&[HydroLoad]>,
) -> Vec<crate::io::ParticleRow> {
    ids.iter()
        .enumerate()
        .map(|(k, id)| {
            let p = world.particle(*id).expect("id from the store");
            let l = loads.map(|l| l[k]).unwrap_or_default();
            crate::io::ParticleRow {
                id: *id,
                x: p.pos.x,
                y: p.pos.y,
                theta: p.theta,
                vx: p.vel.x,
                vy: p.vel.y,
                omega: p.omega,
                fx: l.force[0],
                fy: l.force[1],
                torque: l.torque,
            }
        })
        .collect()
}

/// (ids, offsets, flat vertices) of the particles `ids`, world coordinates in metres.
pub fn polygons_of(world: &DemWorld, ids: &[u64]) -> (Vec<u64>, Vec<u64>, Vec<f64>) {
    let mut offsets = vec![0u64];
    let mut verts = Vec::new();
    for id in ids {
        let p = world.particle(*id).expect("id from the store");
        for v in &p.world_vertices {
            verts.push(v.x);
            verts.push(v.y);
        }
        offsets.push((verts.len() / 2) as u64);
    }
    (ids.to_vec(), offsets, verts)
}
