//! The coupled runs' DEM sub-cycling (`DemWorld::activity_pairs` + `advance_adaptive`) with
//! its neighbour list and its thread-parallel pair contacts and drifts (issue #20, item 4):
//! an elastic concave–concave collision still conserves energy; the neighbour list gives
//! way to the broad phase when a particle outruns half the skin, with the same bits; the
//! results are the same bits on 1 and 3 threads.

use std::sync::Arc;

use polylbm::dem::world::DemSettings;
use polylbm::dem::{ContactLaw, ContactParams, DemWorld, Domain, Particle, Walls};
use polylbm::geometry::{Polygon, Vec2};

/// The states (x, y, θ, V, ω) of every particle in id order, as bits.
fn states(w: &DemWorld) -> Vec<u64> {
    let mut v: Vec<_> = w.store().as_slice().iter().collect();
    v.sort_by_key(|p| p.id);
    v.iter()
        .flat_map(|p| [p.pos.x, p.pos.y, p.theta, p.vel.x, p.vel.y, p.omega])
        .map(f64::to_bits)
        .collect()
}

/// The coupling's skin rule (src/parallel/particles.rs `select`): max(min_skin,
/// 3 v_max Δt), v_max the fastest vertex speed |V| + |ω| r, m.
fn skin(w: &DemWorld, min_skin: f64, dt_outer: f64) -> f64 {
    let vmax = w
        .store()
        .as_slice()
        .iter()
        .map(|p| p.vel.norm() + p.omega.abs() * p.radius)
        .fold(0.0, f64::max);
    min_skin.max(3.0 * vmax * dt_outer)
}

/// Two 5- and 4-point stars (the concave–concave case of tests/dem_energy.rs: Hertz
/// k_n = 1e9 N/m³ or linear 1e6 N/m², frictionless, e = 1, 1000 kg/m³, 0.1 m/s each,
/// spinning) collide through `DemWorld::advance_adaptive` with LBM-like outer steps of
/// 1e-5 s and the activity pass of every outer step (min skin 0.2 mm): far apart they take
/// one step of the outer Δt, near each other they sub-cycle with the neighbour list. The
/// sub-step is the resolved one of tests/dem_energy.rs: n_sub = 50 (2e-7 s) for Hertz,
/// 143 (≈ 7e-8 s) for the linear law.
///
/// Returns max over the outer steps of |E − E₀|/E₀, the peak contact energy / E₀, and the
/// numbers of outer steps taken with and without sub-cycling.
fn star_collision(
    law: ContactLaw,
    (tha, thb, wa, wb): (f64, f64, f64, f64),
    dy: f64,
) -> (f64, f64, usize, usize) {
    let (kn, n_sub) = match law {
        ContactLaw::Hertz => (1e9, 50),
        ContactLaw::Linear => (1e6, 143),
    };
    let cp = ContactParams {
        law,
        kn,
        kt: 0.0,
        mu: 0.0,
        restitution: 1.0,
        tangential_damping: 1.0,
    };
    let mut s = DemSettings::new(
        cp,
        Domain {
            min: Vec2::new(-0.05, -0.05),
            max: Vec2::new(0.05, 0.05),
        },
    );
    s.walls = Walls::none();
    s.n_sub = Some(n_sub);
    let mut w = DemWorld::new(s).unwrap();
    let star5 = Arc::new(Polygon::star(5, 0.012, 0.005, 0.0).unwrap());
    let star4 = Arc::new(Polygon::star(4, 0.011, 0.004, 0.0).unwrap());
    w.add(
        Particle::new(1, star5, 1000.0, Vec2::new(-0.0135, dy), tha)
            .with_velocity(Vec2::new(0.1, 0.0), wa),
    )
    .unwrap();
    w.add(
        Particle::new(2, star4, 1000.0, Vec2::new(0.0135, 0.0), thb)
            .with_velocity(Vec2::new(-0.1, 0.01), wb),
    )
    .unwrap();
    w.compute_forces(0.0);
    let e0 = w.energy().total();
    let dt_outer = 1e-5;
    let (mut err, mut peak) = (0.0_f64, 0.0_f64);
    let (mut sub_cycled, mut single) = (0, 0);
    for _ in 0..12_000 {
        let act = w.activity_pairs(skin(&w, 2e-4, dt_outer));
        if act.flags.iter().any(|&f| f) {
            sub_cycled += 1;
        } else {
            single += 1;
        }
        w.advance_adaptive(dt_outer, act, true, &mut |_| {})
            .unwrap();
        let e = w.energy();
        err = err.max((e.total() - e0).abs() / e0);
        peak = peak.max(e.contact / e0);
    }
    assert!(
        w.energy().contact == 0.0,
        "the stars must separate by the end"
    );
    (err, peak, sub_cycled, single)
}

/// |ΔE|/E < 1e-6 (issue #20: "an elastic concave–concave collision with the new
/// sub-cycling conserves energy to |ΔE|/E < 1e-6"; the same bound and sub-steps as the
/// plain velocity-Verlet test in tests/dem_energy.rs), for three initial angles and spins
/// and both laws; the collision is real (peak contact energy > 1e-3 E) and the run used
/// both the single long steps and the sub-cycles.
#[test]
fn elastic_star_collision_with_adaptive_subcycling_conserves_energy() {
    for (k, &spin) in [
        (0.3, 1.1, 2.0, -3.0),
        (1.7, 0.2, -5.0, 1.0),
        (0.9, 2.6, 0.0, 8.0),
    ]
    .iter()
    .enumerate()
    {
        let dy = 0.003 * k as f64 - 0.003;
        for law in [ContactLaw::Hertz, ContactLaw::Linear] {
            let (err, peak, sub, single) = star_collision(law, spin, dy);
            println!(
                "case {k} {law:?}: max|dE|/E = {err:.2e}, peak contact energy / E = {peak:.3}, \
                 {sub} outer steps sub-cycled, {single} single"
            );
            assert!(
                peak > 1e-3,
                "case {k} {law:?}: no real collision (peak {peak})"
            );
            assert!(
                sub > 0 && single > 0,
                "case {k} {law:?}: {sub} sub-cycled, {single} single"
            );
            assert!(err < 1e-6, "case {k} {law:?}: |dE|/E = {err:e}");
        }
    }
}

/// A 6 cm box of 120 hexagons and 5-point stars (circumradii 2 and 2.2 mm, alternating, 0.1 mm
/// apart at the closest, 2000 kg/m³) thrown at each other at up to 0.1 m/s under gravity, with friction and restitution, through
/// `advance_adaptive` with automatic n_sub.
fn pile() -> DemWorld {
    let cp = ContactParams {
        law: ContactLaw::Hertz,
        kn: 1e8,
        kt: 1e6,
        mu: 0.3,
        restitution: 0.5,
        tangential_damping: 1.0,
    };
    let mut s = DemSettings::new(
        cp,
        Domain {
            min: Vec2::new(0.0, 0.0),
            max: Vec2::new(0.06, 0.06),
        },
    );
    s.walls = Walls::all();
    s.gravity = Vec2::new(0.0, -9.81);
    let mut w = DemWorld::new(s).unwrap();
    let hex = Arc::new(Polygon::regular(6, 0.002, 0.0).unwrap());
    let star = Arc::new(Polygon::star(5, 0.0022, 0.0011, 0.0).unwrap());
    let pitch = 0.002 + 0.0022 + 0.0001;
    let mut id = 0;
    for row in 0..10 {
        for col in 0..12 {
            id += 1;
            let shape = if (row + col) % 2 == 0 { &hex } else { &star };
            let pos = Vec2::new(0.0025 + pitch * col as f64, 0.0025 + pitch * row as f64);
            // Deterministic, varied velocities and spins.
            let f = (id as f64 * 0.618_033_988_75).fract() - 0.5;
            let g = (id as f64 * 0.414_213_562_37).fract() - 0.5;
            let p = Particle::new(id, shape.clone(), 2000.0, pos, 0.37 * id as f64)
                .with_velocity(Vec2::new(0.2 * f, 0.2 * g), 20.0 * f * g);
            w.add(p).unwrap();
        }
    }
    w
}

/// The pile run for 100 outer steps of 1e-4 s (min skin 0.1 mm, so every particle sub-cycles),
/// returning its states after each step and the most candidate pairs and sub-cycling
/// particles seen.
fn run_pile() -> (Vec<Vec<u64>>, usize, usize) {
    let mut w = pile();
    let dt = 1e-4;
    let (mut pairs, mut active) = (0, 0);
    let mut out = Vec::new();
    for _ in 0..100 {
        let act = w.activity_pairs(skin(&w, 1e-4, dt));
        active = active.max(act.flags.iter().filter(|&&f| f).count());
        w.advance_adaptive(dt, act, true, &mut |_| {}).unwrap();
        pairs = pairs.max(w.stats().candidate_pairs);
        out.push(states(&w));
    }
    (out, pairs, active)
}

/// The same bits on a rayon pool of 1 and of 3 threads: the pair contacts run in chunks on
/// the threads when there are at least 32 candidate pairs and the drifts when at least 64
/// particles drift, and both are met here (asserted), so the parallel paths are the ones
/// compared with the sequential ones.
#[test]
fn subcycled_pile_is_the_same_bits_on_one_and_three_threads() {
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let (one, pairs, active) = pool(1).install(run_pile);
    let (three, _, _) = pool(3).install(run_pile);
    assert!(
        pairs >= 32,
        "only {pairs} candidate pairs: the parallel contacts never ran"
    );
    assert!(
        active >= 64,
        "only {active} sub-cycling particles: the parallel drifts never ran"
    );
    for (k, (a, b)) in one.iter().zip(&three).enumerate() {
        assert!(a == b, "outer step {k}: 1 and 3 threads differ");
    }
}

/// Two hexagons (5 mm circumradius) resting 5 µm above the floor (so both sub-cycle) close
/// at 1 m/s from 50 µm apart with a skin of 10 µm: the pair is not in the neighbour list
/// (farther than 2 skins) yet touches within the outer step of 1e-4 s, once each has moved
/// more than half the skin. The sub-cycles must then fall back to the broad phase: `a`
/// (neighbour list and separations) and `b` (the flags alone: the broad phase at every
/// sub-step) agree to the last bit and the pair collides.
#[test]
fn neighbour_list_gives_way_to_the_broad_phase_when_a_particle_outruns_half_the_skin() {
    let cp = ContactParams {
        law: ContactLaw::Hertz,
        kn: 1e9,
        kt: 1e6,
        mu: 0.3,
        restitution: 0.5,
        tangential_damping: 1.0,
    };
    let mut s = DemSettings::new(
        cp,
        Domain {
            min: Vec2::new(0.0, 0.0),
            max: Vec2::new(0.1, 0.1),
        },
    );
    s.walls = Walls::all();
    s.n_sub = Some(50);
    let mut w = DemWorld::new(s).unwrap();
    let hex = Arc::new(Polygon::regular(6, 0.005, 0.0).unwrap());
    // θ = 0: vertices at ±5 mm along x, the lowest at y − 5 sin 60° mm.
    let y = 0.005 * (std::f64::consts::PI / 3.0).sin() + 5e-6;
    let gap = 5e-5;
    for (id, x, v) in [(1, 0.04, 0.5), (2, 0.05 + gap, -0.5)] {
        let p = Particle::new(id, hex.clone(), 2000.0, Vec2::new(x, y), 0.0)
            .with_velocity(Vec2::new(v, 0.0), 0.0);
        w.add(p).unwrap();
    }
    let (mut a, mut b) = (w.clone(), w);
    let (dt, skin) = (1e-4, 1e-5);
    let act = a.activity_pairs(skin);
    assert_eq!(act.flags, vec![true, true], "both sub-cycle (the floor)");
    assert!(act.near.is_empty(), "the pair is not in the neighbour list");
    let flags = b.activity(skin);
    a.advance_adaptive(dt, act, true, &mut |_| {}).unwrap();
    b.advance_adaptive(dt, flags.into(), true, &mut |_| {})
        .unwrap();
    assert!(!a.pair_history().is_empty(), "the pair did not collide");
    assert_eq!(states(&a), states(&b));
}
