//! Activity detection: which particles may touch something within an outer step (the
//! ones that sub-cycle in [`DemWorld::advance_adaptive`]), the separations that let the
//! sub-cycles skip the clipping of pairs still provably apart, and the selection state the
//! stages read while the sub-cycles run.

use super::settings::DemSettings;
use super::{DemWorld, Side};
use crate::dem::particle::Particle;
use crate::geometry::Vec2;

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
    pub(super) gaps: Vec<f64>,
    /// Lower bound of every other pair's separation, m (2·skin; 0 when unknown).
    pub(super) far: f64,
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
///
/// The listed pairs are also the sub-cycles' neighbour list (a Verlet list with the skin of
/// the outer step, LIGGGHTS-style, rebuilt once per outer step by the activity pass): while
/// no sub-cycling vertex has moved half of `far`, every unlisted pair is proven apart by
/// the same test, so the candidate pairs are the listed ones whose boxes overlap and the
/// broad phase need not run at every sub-step ([`Separations::covers_unlisted`]).
#[derive(Clone, Debug, Default)]
pub(super) struct Separations {
    /// (pair ids, separation at the start), sorted by ids.
    gaps: Vec<((u64, u64), f64)>,
    /// The pairs of `gaps` as storage indices (lower id first) with their separation, m,
    /// in the same order (sorted by ids).
    list: Vec<(usize, usize, f64)>,
    /// Lower bound of every unlisted pair's separation at the start, m.
    far: f64,
    /// (x⁰, θ⁰) per storage index.
    start: Vec<(Vec2, f64)>,
}

/// Rounding allowance of the separation test, relative to the pair's circumradii (vertex
/// coordinates and the gap carry errors of order 1e-16 of the coordinates; this is far
/// above that and far below any contact scale).
const SEPARATION_SLACK: f64 = 1e-9;

impl Separations {
    /// The separations of an [`Activity`]'s `near` pairs (`gaps`, m, in the same order) and
    /// the bound `far` (m) of the others, measured with the particles at `start` ((x⁰ in m,
    /// θ⁰ in rad) per storage index). Sorted by pair ids; a pair listed twice (periodic
    /// images) keeps its smallest separation.
    /// `index_of` gives the storage index of an id (every listed id must have one).
    pub(super) fn new(
        near: Vec<(u64, u64)>,
        gaps: Vec<f64>,
        far: f64,
        start: Vec<(Vec2, f64)>,
        index_of: impl Fn(u64) -> Option<usize>,
    ) -> Self {
        let mut sep: Vec<((u64, u64), f64)> = near.into_iter().zip(gaps).collect();
        sep.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
        sep.dedup_by_key(|x| x.0);
        let list = sep
            .iter()
            .map(|&((a, b), g)| {
                let ix = |id| index_of(id).expect("a listed pair's particles are held");
                (ix(a), ix(b), g)
            })
            .collect();
        Separations {
            gaps: sep,
            list,
            far,
            start,
        }
    }

    /// The listed pairs: storage indices (lower id first) and separation at the start (m),
    /// sorted by ids.
    pub(super) fn list(&self) -> &[(usize, usize, f64)] {
        &self.list
    }

    /// How far any vertex of `p` (storage index `k`) may have moved since the start, m:
    /// |x − x⁰| (minimum image) + |θ − θ⁰| r.
    fn moved(&self, p: &Particle, k: usize, settings: &DemSettings) -> f64 {
        let (x0, t0) = self.start[k];
        let d = settings.periodic.min_image(&settings.domain, p.pos - x0);
        d.norm() + (p.theta - t0).abs() * p.radius
    }

    /// Whether every pair of particles flagged in `mask` that is not listed is proven apart
    /// by [`apart`](Self::apart) now: with d_max the largest displacement bound and r_max the
    /// largest circumradius of the flagged particles, (far − d_max) − d_max >
    /// SLACK (r_max + r_max). Rounding is monotone, so this implies far − d_a − d_b >
    /// SLACK (r_a + r_b) for every flagged pair, evaluated as `apart` does. Then the
    /// listed pairs are all the candidates (see the type's doc).
    ///
    /// `moved` gets every flagged particle's displacement bound (m, per storage index; 0
    /// for the others), for [`apart_with_gap`](Self::apart_with_gap).
    pub(super) fn covers_unlisted(
        &self,
        ps: &[Particle],
        mask: &[bool],
        settings: &DemSettings,
        moved: &mut Vec<f64>,
    ) -> bool {
        moved.clear();
        moved.resize(ps.len(), 0.0);
        if self.far <= 0.0 {
            return false;
        }
        let (mut d_max, mut r_max) = (0.0_f64, 0.0_f64);
        for (k, p) in ps.iter().enumerate() {
            if mask[k] {
                let d = self.moved(p, k, settings);
                moved[k] = d;
                d_max = d_max.max(d);
                r_max = r_max.max(p.radius);
            }
        }
        (self.far - d_max) - d_max > SEPARATION_SLACK * (r_max + r_max)
    }

    /// [`apart`](Self::apart) for a listed pair of flagged particles whose separation at the
    /// start `gap` (m) is known, with the displacement bounds `moved` that
    /// [`covers_unlisted`](Self::covers_unlisted) computed (the same numbers, no search).
    pub(super) fn apart_with_gap(
        ps: &[Particle],
        i: usize,
        j: usize,
        gap: f64,
        moved: &[f64],
    ) -> bool {
        clear_of(gap, moved[i], moved[j], &ps[i], &ps[j])
    }

    /// Whether particles i and j (storage indices) are provably disjoint now.
    pub(super) fn apart(
        &self,
        ps: &[Particle],
        i: usize,
        j: usize,
        settings: &DemSettings,
    ) -> bool {
        let (a, b) = (&ps[i], &ps[j]);
        let key = (a.id.min(b.id), a.id.max(b.id));
        let gap = match self.gaps.binary_search_by(|x| x.0.cmp(&key)) {
            Ok(k) => self.gaps[k].1,
            Err(_) => self.far,
        };
        clear_of(
            gap,
            self.moved(a, i, settings),
            self.moved(b, j, settings),
            a,
            b,
        )
    }
}

/// Whether particles `a` and `b`, `gap` (m) apart at the step's start, whose vertices have
/// since moved at most `da` and `db` (m), are still provably disjoint (the rounding
/// allowance [`SEPARATION_SLACK`] of their circumradii kept).
fn clear_of(gap: f64, da: f64, db: f64, a: &Particle, b: &Particle) -> bool {
    gap - da - db > SEPARATION_SLACK * (a.radius + b.radius)
}

/// The sub-cycle selection of [`DemWorld::advance_adaptive`], made from its [`Activity`]
/// and held in the world only while that function runs (`None` outside it: every stage
/// visits every particle). The stages read it: the kicks, drifts and finiteness checks visit
/// only `visit`; the force evaluation (which is handed it as an argument) takes its wall
/// contacts from `visit`, bins and pairs only the particles flagged in `sub_cycling`'s mask,
/// and skips the pairs its separations prove apart.
#[derive(Clone, Debug)]
pub(super) struct Selection {
    /// The mobile particles the stages visit (storage indices in id order).
    pub(super) visit: Vec<usize>,
    /// Per storage index: whether it is in `visit`.
    pub(super) visits: Vec<bool>,
    /// While the flagged particles sub-cycle; `None` during the single long step of the
    /// others (which evaluates no force).
    pub(super) sub_cycling: Option<SubCycling>,
}

/// The part of a [`Selection`] that restricts the force evaluation to the sub-cycling
/// particles.
#[derive(Clone, Debug)]
pub(super) struct SubCycling {
    /// Per particle (storage index): whether it sub-cycles (only these are binned and pair).
    pub(super) mask: Vec<bool>,
    /// The separations at the outer step's start.
    pub(super) separations: Separations,
}

impl Selection {
    /// The selection visiting `visit` (storage indices in id order) of `n` particles, with
    /// the sub-cycling restriction `sub_cycling`.
    pub(super) fn new(visit: Vec<usize>, n: usize, sub_cycling: Option<SubCycling>) -> Self {
        let mut visits = vec![false; n];
        visit.iter().for_each(|&i| visits[i] = true);
        Selection {
            visit,
            visits,
            sub_cycling,
        }
    }

    /// The sub-cycling mask, if any.
    pub(super) fn mask(&self) -> Option<&[bool]> {
        self.sub_cycling.as_ref().map(|c| &c.mask[..])
    }

    /// The separations at the outer step's start, if any.
    pub(super) fn separations(&self) -> Option<&Separations> {
        self.sub_cycling.as_ref().map(|c| &c.separations)
    }
}

impl DemWorld {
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
}
