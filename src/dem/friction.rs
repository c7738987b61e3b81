//! Tangential friction (paper Eq. 8) with a tangential dashpot, and the per-contact history.
//!
//! F_t ← R(F_t^{old}) − k_t ΔS, |F_t| ≤ μ |F_n|: ΔS is the relative tangential displacement of
//! the two bodies at the contact point during the step (relative velocity at the contact point
//! at mid-step × Δt, projected on the tangent), R rotates the stored spring into the current
//! tangent direction keeping its length (2D: project onto t and restore the magnitude).
//!
//! # Tangential damping
//!
//! An undamped tangential spring oscillates against the inertia of the bodies: a block that
//! goes from sticking to sliding from rest keeps ringing, the contact point's tangential
//! velocity keeps changing sign, the spring keeps unloading below the Coulomb limit, and the
//! mean friction is too low (μ_eff ≈ 0.47 for μ = 0.5 on a 35° incline). A linear dashpot in
//! parallel with the spring (the spring–dashpot–slider of Cundall & Strack 1979, Géotechnique
//! 29(1), 47–65; in the form of Luding 2008, Granular Matter 10, 235–246, §2.4) damps it:
//!
//! * trial force F* = R(F_s^{old}) − k_t ΔS − c_t v_t t, with v_t = v_rel · t (m/s);
//! * stick (|F*| ≤ μ|F_n|): F_t = F*, the spring keeps F_s = R(F_s^{old}) − k_t ΔS;
//! * slide (|F*| > μ|F_n|): F_t = μ|F_n| F*/|F*| (Coulomb) and the spring is reset to the
//!   Coulomb force, F_s = F_t, so that sliding dissipates through the slider only and the
//!   force is continuous when the contact sticks again.
//!
//! c_t = 2 ζ_t √(m_t k_t) (kg/(m·s) per unit depth, i.e. N/m per m/s), where ζ_t is the
//! damping ratio ([`crate::dem::ContactParams::tangential_damping`]; 1 = critical, 0 = the
//! undamped spring) and m_t the effective mass of the contact point in the tangential direction,
//! rotation included ([`tangential_mass`]): 1/m_t = Σ_bodies 1/m + ((x_c − c) × t)²/I. The
//! dashpot acts only where the spring does (k_t > 0 and μ > 0): frictionless contacts stay
//! exactly energy conserving.
//!
//! A contact is identified by the pair of ids (lower first) and, since a concave pair can touch
//! in several regions, by its contact point: each region of this step takes the stored state
//! whose contact point is nearest, if closer than the larger of the two chord widths. Unmatched
//! regions start a new spring; states not matched are dropped (the contact ended).

use crate::dem::contact::cross;
use crate::geometry::Vec2;

/// History of one contact (one overlap region of one pair), kept across steps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactState {
    /// Contact point of the last step, m.
    pub point: Vec2,
    /// Chord width d of the last step, m.
    pub width: f64,
    /// Overlap area of the last step, m².
    pub area: f64,
    /// Largest area on the elastic loading curve so far, m² (restitution branch, see
    /// [`crate::dem::ContactParams::normal_branch`]).
    pub area_max: f64,
    /// Tangential spring force on polygon a (the lower id), N/m.
    pub spring: Vec2,
    /// Whether the spring was capped by Coulomb's limit at the last step.
    pub sliding: bool,
}

/// Key of a wall in [`ContactHistory`]: `(particle id, WALL_KEY_BASE + side index)`.
pub const WALL_KEY_BASE: u64 = u64::MAX - 16;

/// Contact states keyed by `(id_a, id_b)`, stored sorted by key (deterministic, mergeable).
///
/// The states of all pairs lie in one array (pair k owns `states[ends[k − 1]..ends[k]]`),
/// so a force evaluation that rebuilds the history into a cleared one allocates nothing:
/// a vector per pair cost one allocation and one free per contact and force evaluation,
/// about a sixth of the DEM's time in a resting pile. Serialised as before (keys and one
/// list of states per key), so checkpoints are unchanged.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(from = "HistoryRepr", into = "HistoryRepr")]
pub struct ContactHistory {
    keys: Vec<(u64, u64)>,
    /// End of each pair's states in `states` (the start is the previous pair's end, or 0):
    /// an empty history holds no allocation, so taking one out of a scratch is free.
    ends: Vec<usize>,
    states: Vec<ContactState>,
}

/// The serialised form of [`ContactHistory`]: the states of each key as their own list.
#[derive(serde::Serialize, serde::Deserialize)]
struct HistoryRepr {
    keys: Vec<(u64, u64)>,
    states: Vec<Vec<ContactState>>,
}

impl From<HistoryRepr> for ContactHistory {
    fn from(r: HistoryRepr) -> Self {
        let mut h = ContactHistory::new();
        for (key, states) in r.keys.into_iter().zip(r.states) {
            h.push_slice(key, &states);
        }
        h
    }
}

impl From<ContactHistory> for HistoryRepr {
    fn from(h: ContactHistory) -> Self {
        HistoryRepr {
            keys: h.keys.clone(),
            states: h.iter().map(|(_, s)| s.to_vec()).collect(),
        }
    }
}

impl ContactHistory {
    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of pairs in contact.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether no pair is in contact.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// Remove everything (keeping the allocations).
    pub fn clear(&mut self) {
        self.keys.clear();
        self.ends.clear();
        self.states.clear();
    }

    /// The states of pair number k.
    fn at(&self, k: usize) -> &[ContactState] {
        let start = if k == 0 { 0 } else { self.ends[k - 1] };
        &self.states[start..self.ends[k]]
    }

    /// Stored states of a pair (empty if the pair was not in contact).
    pub fn get(&self, key: (u64, u64)) -> &[ContactState] {
        match self.keys.binary_search(&key) {
            Ok(i) => self.at(i),
            Err(_) => &[],
        }
    }

    /// [`get`](Self::get) for lookups made in increasing key order, as one force evaluation
    /// makes them (walls by particle id and side, then pairs in broad-phase order):
    /// `cursor` (0 before the first lookup of a pass) moves past the smaller keys, so each
    /// lookup costs a search over the distance from the last one instead of a binary search
    /// of the whole history (2 % of a resting pile's run with k_n = 1e8, profiled). A key
    /// below the last one looked up falls back to the binary search; the result is always
    /// that of `get`.
    pub fn get_in_order(&self, key: (u64, u64), cursor: &mut usize) -> &[ContactState] {
        let mut c = (*cursor).min(self.keys.len());
        if c > 0 && self.keys[c - 1] >= key {
            return self.get(key);
        }
        // Galloping from the cursor: O(log distance), so a sparse pass (the sub-cycles of a
        // few touching particles in a large history) is no slower than binary searches.
        let mut step = 1;
        while c + step < self.keys.len() && self.keys[c + step] < key {
            c += step;
            step *= 2;
        }
        let end = (c + step + 1).min(self.keys.len());
        c += self.keys[c..end].partition_point(|k| *k < key);
        *cursor = c;
        if c < self.keys.len() && self.keys[c] == key {
            self.at(c)
        } else {
            &[]
        }
    }

    /// Append the states of a pair; keys must be pushed in increasing order (the broad phase
    /// order) or the history is re-sorted by [`ContactHistory::finish`].
    pub fn push(&mut self, key: (u64, u64), states: Vec<ContactState>) {
        self.push_slice(key, &states);
    }

    /// [`push`](Self::push) from a slice (no allocation once the history has grown).
    pub fn push_slice(&mut self, key: (u64, u64), states: &[ContactState]) {
        if !states.is_empty() {
            self.keys.push(key);
            self.states.extend_from_slice(states);
            self.ends.push(self.states.len());
        }
    }

    /// Rebuild from (key, states) in the given order.
    fn rebuild<'a>(&mut self, parts: impl IntoIterator<Item = ((u64, u64), &'a [ContactState])>) {
        let mut h = ContactHistory::new();
        for (key, states) in parts {
            h.push_slice(key, states);
        }
        *self = h;
    }

    /// Ensure keys are sorted (stable, so each pair's regions keep their order).
    pub fn finish(&mut self) {
        if self.keys.windows(2).all(|w| w[0] < w[1]) {
            return;
        }
        let mut idx: Vec<usize> = (0..self.keys.len()).collect();
        idx.sort_by_key(|&i| self.keys[i]);
        let old = std::mem::take(self);
        self.rebuild(idx.iter().map(|&i| (old.keys[i], old.at(i))));
    }

    /// All pairs and states in key order (for checkpoints and migration).
    pub fn iter(&self) -> impl Iterator<Item = ((u64, u64), &[ContactState])> {
        self.keys
            .iter()
            .copied()
            .enumerate()
            .map(|(k, key)| (key, self.at(k)))
    }

    /// Add the entries of `other` whose keys are not here yet, keeping key order (migration:
    /// a particle arriving on a rank brings the states of its contacts; a pair known on
    /// both sides holds the same states there, so the first copy wins).
    pub fn merge(&mut self, other: impl IntoIterator<Item = ((u64, u64), Vec<ContactState>)>) {
        let mut add: Vec<((u64, u64), Vec<ContactState>)> = Vec::new();
        for (key, states) in other {
            if states.is_empty() || self.keys.binary_search(&key).is_ok() {
                continue;
            }
            // The first copy of a key wins among the new entries too.
            if add.iter().all(|(k, _)| *k != key) {
                add.push((key, states));
            }
        }
        if add.is_empty() {
            return;
        }
        add.sort_by_key(|(k, _)| *k);
        let old = std::mem::take(self);
        let mut merged: Vec<((u64, u64), &[ContactState])> = old.iter().collect();
        merged.extend(add.iter().map(|(k, s)| (*k, s.as_slice())));
        merged.sort_by_key(|(k, _)| *k);
        self.rebuild(merged);
    }

    /// Keep only the pairs for which `keep(key)` is true (e.g. drop pairs of a migrated particle).
    pub fn retain(&mut self, mut keep: impl FnMut((u64, u64)) -> bool) {
        if self.keys.iter().all(|k| keep(*k)) {
            return;
        }
        let old = std::mem::take(self);
        let kept: Vec<bool> = old.keys.iter().map(|k| keep(*k)).collect();
        self.rebuild(old.iter().zip(kept).filter(|(_, k)| *k).map(|(e, _)| e));
    }
}

/// Match this step's regions (contact point, chord width) to last step's states of the same
/// pair: for each region in order, the nearest unused state closer than max(d_old, d_new),
/// into `out` (cleared first; `used` is scratch, so nothing is allocated once grown).
pub fn match_regions_into(
    old: &[ContactState],
    new: impl Iterator<Item = (Vec2, f64)>,
    used: &mut Vec<bool>,
    out: &mut Vec<Option<usize>>,
) {
    used.clear();
    used.resize(old.len(), false);
    out.clear();
    out.extend(new.map(|(p, w)| {
        let mut best: Option<(usize, f64)> = None;
        for (k, s) in old.iter().enumerate() {
            if used[k] {
                continue;
            }
            let dist = (s.point - p).norm();
            if dist <= s.width.max(w) && best.map_or(true, |(_, bd)| dist < bd) {
                best = Some((k, dist));
            }
        }
        best.map(|(k, _)| {
            used[k] = true;
            k
        })
    }));
}

/// Incremental tangential spring with the Coulomb cap (paper Eq. 8), without damping.
///
/// `old` is the stored spring force on a (N/m), `normal` the unit normal, `v_rel` the velocity
/// of a relative to b at the contact point (m/s), `dt` the step (s), `kt` in N/m², `cap` = μ|F_n|
/// (N/m). Returns the new spring force on a and whether it slides (was capped). Same as
/// [`tangential_update_damped`] with c_t = 0.
pub fn tangential_update(
    old: Vec2,
    normal: Vec2,
    v_rel: Vec2,
    dt: f64,
    kt: f64,
    cap: f64,
) -> (Vec2, bool) {
    let r = tangential_update_damped(old, normal, v_rel, dt, kt, 0.0, cap);
    (r.spring, r.sliding)
}

/// Result of [`tangential_update_damped`] (forces on polygon a, per unit depth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentialForce {
    /// Elastic part to store in the history, N/m.
    pub spring: Vec2,
    /// Total tangential force (spring + dashpot, capped), N/m.
    pub total: Vec2,
    /// Whether the Coulomb cap was active.
    pub sliding: bool,
}

/// Spring–dashpot–slider tangential force (see the module doc; Cundall & Strack 1979,
/// Luding 2008 §2.4).
///
/// F* = R(old) − k_t (v_t Δt) t − c_t v_t t with t = ẑ × n and v_t = v_rel · t; if
/// |F*| > `cap` = μ|F_n| the force is scaled to the cap and the spring set to it. Units: `old`
/// N/m, `v_rel` m/s, `dt` s, `kt` N/m², `ct` N·s/m² (N/m per m/s), `cap` N/m.
pub fn tangential_update_damped(
    old: Vec2,
    normal: Vec2,
    v_rel: Vec2,
    dt: f64,
    kt: f64,
    ct: f64,
    cap: f64,
) -> TangentialForce {
    // Tangent t = ẑ × n (Eq. 7 up to sign; only the line matters).
    let t = Vec2::new(-normal.y, normal.x);
    let along = old.dot(&t);
    let mag = old.norm();
    let rotated = if along >= 0.0 { mag * t } else { -mag * t };
    let vt = v_rel.dot(&t);
    let spring = rotated - kt * (vt * dt) * t;
    let trial = spring - (ct * vt) * t;
    let fm = trial.norm();
    if fm > cap {
        let s = if fm > 0.0 { cap / fm } else { 0.0 };
        let total = trial * s;
        TangentialForce {
            spring: total,
            total,
            sliding: true,
        }
    } else {
        TangentialForce {
            spring,
            total: trial,
            sliding: false,
        }
    }
}

/// Inverse effective mass of one body at contact point `x` for a push along the unit tangent
/// `t`, 1/kg·m (per unit depth): 1/m + ((x − c) × t)²/I, with `mass` in kg/m, `inertia` in
/// kg·m (per unit depth), centroid `c` in m. The response of a free rigid body: an impulse J t
/// at x changes the velocity of the material point at x along t by J (1/m + r_⊥²/I).
#[inline]
pub fn inverse_point_mass(mass: f64, inertia: f64, c: Vec2, x: Vec2, t: Vec2) -> f64 {
    let rt = cross(x - c, t);
    1.0 / mass + rt * rt / inertia
}

/// Effective tangential mass m_t of a contact, kg/m: 1/m_t = the sum of
/// [`inverse_point_mass`] over the bodies that can move (`None` for a wall or a fixed body).
/// Returns +∞ if neither can move.
pub fn tangential_mass(inv_a: Option<f64>, inv_b: Option<f64>) -> f64 {
    let inv = inv_a.unwrap_or(0.0) + inv_b.unwrap_or(0.0);
    if inv > 0.0 {
        1.0 / inv
    } else {
        f64::INFINITY
    }
}

/// Tangential dashpot coefficient c_t = 2 ζ_t √(m_t k_t), N·s/m² per unit depth (critical for
/// ζ_t = 1: the spring k_t on the mass m_t then returns to rest without overshoot). Zero when
/// ζ_t = 0, k_t = 0 or m_t is infinite (nothing can move).
#[inline]
pub fn tangential_dashpot(zeta: f64, kt: f64, m_t: f64) -> f64 {
    if zeta > 0.0 && kt > 0.0 && m_t.is_finite() {
        2.0 * zeta * (m_t * kt).sqrt()
    } else {
        0.0
    }
}

/// Torque about the centroid `c` of a force `f` applied at `x`: (x − c) × f, N.
#[inline]
pub fn torque_of(f: Vec2, x: Vec2, c: Vec2) -> f64 {
    cross(x - c, f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_in_order_give_what_get_gives() {
        let mut h = ContactHistory::new();
        let keys = [
            (1, 2),
            (1, 5),
            (2, 3),
            (4, WALL_KEY_BASE),
            (4, WALL_KEY_BASE + 2),
        ];
        for (k, key) in keys.iter().enumerate() {
            h.push(*key, vec![state(k as f64 + 1.0); k % 2 + 1]);
        }
        // Increasing passes with misses before, between and after the stored keys, one
        // that repeats a key, and one that goes back (the binary-search fallback).
        let passes: [&[(u64, u64)]; 4] = [
            &[
                (0, 9),
                (1, 2),
                (1, 3),
                (1, 5),
                (2, 3),
                (3, 1),
                (4, WALL_KEY_BASE + 2),
                (9, 9),
            ],
            &[(1, 5), (1, 5), (4, WALL_KEY_BASE)],
            &[(2, 3), (1, 2), (1, 5), (0, 1), (4, WALL_KEY_BASE + 2)],
            &[(9, 9), (1, 2)],
        ];
        for pass in passes {
            let mut cursor = 0;
            for key in pass {
                assert_eq!(h.get_in_order(*key, &mut cursor), h.get(*key), "{key:?}");
            }
        }
        assert!(ContactHistory::new()
            .get_in_order((1, 2), &mut 0)
            .is_empty());
        // A larger history (every third pair of 0..40²) and sorted random subsets of all
        // keys, sparse and dense (the galloping search), plus an unsorted pass.
        let mut h = ContactHistory::new();
        for a in 0..40u64 {
            for b in a + 1..40 {
                if (a * 40 + b) % 3 == 0 {
                    h.push((a, b), vec![state((a * 40 + b) as f64)]);
                }
            }
        }
        let mut x = 12345u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            x >> 33
        };
        for density in [1, 5, 50, 400] {
            let mut pass: Vec<(u64, u64)> = (0..40u64)
                .flat_map(|a| (a + 1..41).map(move |b| (a, b)))
                .collect();
            pass.retain(|_| next() % density == 0);
            if density == 400 {
                pass.reverse();
            }
            let mut cursor = 0;
            for key in &pass {
                assert_eq!(h.get_in_order(*key, &mut cursor), h.get(*key), "{key:?}");
            }
        }
    }

    fn state(x: f64) -> ContactState {
        ContactState {
            point: Vec2::new(x, -x),
            width: 0.5,
            area: x * 1e-3,
            area_max: x * 2e-3,
            spring: Vec2::new(0.25 * x, 0.0),
            sliding: x > 2.0,
        }
    }

    #[test]
    fn history_serialises_as_keys_and_one_list_per_pair() {
        // Checkpoints written before the flat storage hold this shape; it must read back
        // and be written the same way.
        let mut h = ContactHistory::new();
        h.push_slice((1, 2), &[state(1.0), state(2.0)]);
        h.push((1, 5), vec![state(3.0)]);
        h.push_slice((2, 3), &[]);
        let json = serde_json::to_value(&h).unwrap();
        let want = serde_json::json!({
            "keys": [[1, 2], [1, 5]],
            "states": [
                [serde_json::to_value(state(1.0)).unwrap(), serde_json::to_value(state(2.0)).unwrap()],
                [serde_json::to_value(state(3.0)).unwrap()],
            ],
        });
        assert_eq!(json, want);
        let back: ContactHistory = serde_json::from_value(json).unwrap();
        assert_eq!(back, h);
        assert_eq!(back.get((1, 2)), &[state(1.0), state(2.0)]);
        assert_eq!(back.get((1, 5)), &[state(3.0)]);
        assert!(back.get((2, 3)).is_empty(), "empty pairs are not stored");
    }

    #[test]
    fn history_merge_retain_and_finish_keep_key_order() {
        let mut h = ContactHistory::new();
        h.push_slice((2, 9), &[state(1.0)]);
        h.push_slice((1, 4), &[state(2.0), state(3.0)]);
        h.finish();
        let keys: Vec<_> = h.iter().map(|(k, _)| k).collect();
        assert_eq!(keys, [(1, 4), (2, 9)]);
        assert_eq!(
            h.get((1, 4)),
            &[state(2.0), state(3.0)],
            "regions keep their order"
        );
        // Known keys keep their states; among new ones the first copy wins.
        h.merge([
            ((2, 9), vec![state(7.0)]),
            ((1, 7), vec![state(4.0)]),
            ((1, 7), vec![state(8.0)]),
            ((0, 3), vec![]),
        ]);
        let keys: Vec<_> = h.iter().map(|(k, _)| k).collect();
        assert_eq!(keys, [(1, 4), (1, 7), (2, 9)]);
        assert_eq!(h.get((2, 9)), &[state(1.0)]);
        assert_eq!(h.get((1, 7)), &[state(4.0)]);
        h.retain(|(a, b)| a != 7 && b != 7);
        let keys: Vec<_> = h.iter().map(|(k, _)| k).collect();
        assert_eq!(keys, [(1, 4), (2, 9)]);
        assert_eq!(h.get((1, 4)), &[state(2.0), state(3.0)]);
        h.clear();
        assert!(h.is_empty() && h.get((1, 4)).is_empty());
    }
}
