//! Contact forces of the DEM: derivatives of the potential, momentum conservation, broad phase,
//! determinism with respect to storage order, and the case schema.

use std::sync::Arc;

use polylbm::dem::broadphase::{brute_force_pairs, BroadPhase};
use polylbm::dem::world::DemSettings;
use polylbm::dem::{Aabb, ContactLaw, ContactParams, DemWorld, Domain, Particle, Walls};
use polylbm::geometry::{Polygon, Vec2};
use proptest::prelude::*;

fn domain() -> Domain {
    Domain {
        min: Vec2::new(-1.0, -1.0),
        max: Vec2::new(1.0, 1.0),
    }
}

fn world(law: ContactLaw, walls: Walls) -> DemWorld {
    let cp = ContactParams {
        law,
        kn: 1e9,
        kt: 0.0,
        mu: 0.0,
        restitution: 1.0,
        tangential_damping: 1.0,
    };
    let mut s = DemSettings::new(cp, domain());
    s.walls = walls;
    DemWorld::new(s).unwrap()
}

fn set_pose(w: &mut DemWorld, id: u64, pos: Vec2, theta: f64) {
    let p = w.store_mut().get_mut(id).unwrap();
    p.pos = pos;
    p.theta = theta;
    p.update_geometry();
    w.invalidate_forces();
}

fn potential_at(w: &mut DemWorld, id: u64, pos: Vec2, theta: f64) -> f64 {
    set_pose(w, id, pos, theta);
    w.compute_forces(0.0);
    w.energy().contact
}

/// Central-difference check of F = −∂φ/∂x and M = −∂φ/∂θ (paper Eqs. 1–2) for particle `id`.
/// Tolerance 1e-6 relative (task requirement); step h = 1e-6 of the size, so the O(h²)
/// truncation (~1e-12) and the round-off ε φ/h (~1e-10) are both far below it.
fn check_fd(w: &mut DemWorld, id: u64, size: f64) {
    let (pos, th) = {
        let p = w.particle(id).unwrap();
        (p.pos, p.theta)
    };
    w.compute_forces(0.0);
    let f = w.particle(id).unwrap().contact_force;
    let m = w.particle(id).unwrap().contact_torque;
    assert!(w.energy().contact > 0.0, "configuration must overlap");
    let h = 1e-6 * size;
    let ex = Vec2::new(h, 0.0);
    let ey = Vec2::new(0.0, h);
    let fx = -(potential_at(w, id, pos + ex, th) - potential_at(w, id, pos - ex, th)) / (2.0 * h);
    let fy = -(potential_at(w, id, pos + ey, th) - potential_at(w, id, pos - ey, th)) / (2.0 * h);
    let ht = 1e-6;
    let mt = -(potential_at(w, id, pos, th + ht) - potential_at(w, id, pos, th - ht)) / (2.0 * ht);
    set_pose(w, id, pos, th);
    let fscale = f.norm();
    let mscale = m.abs().max(fscale * size);
    assert!((fx - f.x).abs() <= 1e-6 * fscale, "Fx {} vs FD {}", f.x, fx);
    assert!((fy - f.y).abs() <= 1e-6 * fscale, "Fy {} vs FD {}", f.y, fy);
    assert!((mt - m).abs() <= 1e-6 * mscale, "M {} vs FD {}", m, mt);
}

#[test]
fn forces_are_derivatives_of_the_potential() {
    let hex = Arc::new(Polygon::regular(6, 0.01, 0.0).unwrap());
    let pent = Arc::new(Polygon::regular(5, 0.008, 0.3).unwrap());
    let star = Arc::new(Polygon::star(5, 0.012, 0.005, 0.0).unwrap());
    let l_shape = Arc::new(
        Polygon::new(&[
            Vec2::new(0.0, 0.0),
            Vec2::new(0.02, 0.0),
            Vec2::new(0.02, 0.006),
            Vec2::new(0.006, 0.006),
            Vec2::new(0.006, 0.02),
            Vec2::new(0.0, 0.02),
        ])
        .unwrap(),
    );
    for law in [ContactLaw::Hertz, ContactLaw::Linear] {
        // convex–convex, convex–concave, concave–concave (several regions), both ids.
        type PairCase = (Arc<Polygon>, Arc<Polygon>, Vec2, f64, f64);
        let cases: Vec<PairCase> = vec![
            (
                hex.clone(),
                pent.clone(),
                Vec2::new(0.0165, 0.002),
                0.1,
                0.7,
            ),
            (
                hex.clone(),
                star.clone(),
                Vec2::new(0.019, -0.003),
                0.05,
                0.2,
            ),
            (
                star.clone(),
                star.clone(),
                Vec2::new(0.0205, 0.001),
                0.0,
                0.63,
            ),
            (
                l_shape.clone(),
                star.clone(),
                Vec2::new(0.012, 0.013),
                0.2,
                0.1,
            ),
        ];
        for (sa, sb, dir, tha, thb) in cases {
            let (ra, rb) = (sa.bounding_radius(), sb.bounding_radius());
            let mut w = world(law, Walls::none());
            let c0 = Vec2::new(0.3, -0.2);
            w.add(Particle::new(1, sa, 1000.0, c0, tha)).unwrap();
            w.add(Particle::new(
                2,
                sb,
                1000.0,
                c0 + dir.normalize() * (ra + rb),
                thb,
            ))
            .unwrap();
            // Approach along `dir` until they overlap, then 3 % of the size deeper.
            let mut dist = ra + rb;
            while potential_at(&mut w, 2, c0 + dir.normalize() * dist, thb) == 0.0 {
                dist -= 1e-4 * (ra + rb);
            }
            dist -= 0.03 * ra;
            set_pose(&mut w, 2, c0 + dir.normalize() * dist, thb);
            w.compute_forces(0.0);
            check_fd(&mut w, 1, 0.01);
            check_fd(&mut w, 2, 0.01);
        }
        // Concave U and a tilted bar across both arms: two disjoint regions, two contacts.
        let u = Arc::new(
            Polygon::new(&[
                Vec2::new(0.0, 0.0),
                Vec2::new(0.03, 0.0),
                Vec2::new(0.03, 0.02),
                Vec2::new(0.02, 0.02),
                Vec2::new(0.02, 0.008),
                Vec2::new(0.01, 0.008),
                Vec2::new(0.01, 0.02),
                Vec2::new(0.0, 0.02),
            ])
            .unwrap(),
        );
        let bar = Arc::new(Polygon::rectangle(0.036, 0.004).unwrap());
        let mut w = world(law, Walls::none());
        let c_u = Vec2::new(0.1, 0.1);
        let c_bar = c_u - u.reference_centroid() + Vec2::new(0.015, 0.0205);
        w.add(Particle::new(1, u.clone(), 1000.0, c_u, 0.0))
            .unwrap();
        w.add(Particle::new(2, bar.clone(), 1000.0, c_bar, 0.05))
            .unwrap();
        w.compute_forces(0.0);
        assert_eq!(w.stats().pair_regions, 2, "U–bar must touch in two regions");
        check_fd(&mut w, 1, 0.01);
        check_fd(&mut w, 2, 0.01);
        // polygon–wall
        let mut w = world(law, Walls::all());
        w.add(Particle::new(
            1,
            star.clone(),
            1000.0,
            Vec2::new(0.2, -0.9915),
            0.37,
        ))
        .unwrap();
        check_fd(&mut w, 1, 0.01);
    }
}

/// A cloud of overlapping convex and concave polygons: Σ F = 0 and Σ (x_c × F + M) = 0 to
/// round-off (action–reaction of every region, paper Eqs. 1–3). Tolerance: 1e-13 of the sum of
/// magnitudes (a few ulps per term).
#[test]
fn contact_forces_conserve_momentum_and_angular_momentum() {
    let mut w = world(ContactLaw::Hertz, Walls::none());
    let shapes = [
        Arc::new(Polygon::regular(4, 0.01, 0.0).unwrap()),
        Arc::new(Polygon::star(4, 0.012, 0.005, 0.0).unwrap()),
        Arc::new(Polygon::disk(0.008, 16).unwrap()),
        Arc::new(Polygon::star(6, 0.011, 0.007, 0.0).unwrap()),
    ];
    let mut id = 0;
    for i in 0..6 {
        for j in 0..6 {
            id += 1;
            let pos = Vec2::new(
                0.3 + 0.017 * i as f64,
                0.2 + 0.017 * j as f64 + 0.002 * (i % 2) as f64,
            );
            let p = Particle::new(
                id,
                shapes[(i + j) % 4].clone(),
                1000.0,
                pos,
                0.37 * id as f64,
            );
            w.add(p.with_velocity(Vec2::new(0.01 * j as f64, -0.02 * i as f64), 0.3 * i as f64))
                .unwrap();
        }
    }
    w.compute_forces(0.0);
    assert!(
        w.stats().pair_regions > 30,
        "regions {}",
        w.stats().pair_regions
    );
    let mut f = Vec2::zeros();
    let mut l = 0.0;
    let mut fs = 0.0;
    let mut ls = 0.0;
    for p in w.store().as_slice() {
        f += p.contact_force;
        let t = p.pos.x * p.contact_force.y - p.pos.y * p.contact_force.x + p.contact_torque;
        l += t;
        fs += p.contact_force.norm();
        ls += p.pos.norm() * p.contact_force.norm() + p.contact_torque.abs();
    }
    assert!(f.norm() <= 1e-13 * fs, "net force {f:?} of {fs}");
    assert!(l.abs() <= 1e-13 * ls, "net torque {l} of {ls}");

    // Dynamics (frictionless, no walls): P and L stay constant to round-off over 2000 steps.
    let p0 = w.momentum();
    let l0 = w.angular_momentum();
    let pscale: f64 = w
        .store()
        .as_slice()
        .iter()
        .map(|p| p.mass * p.vel.norm())
        .sum();
    let lscale: f64 = w
        .store()
        .as_slice()
        .iter()
        .map(|p| p.mass * p.pos.norm() * p.vel.norm() + p.inertia * p.omega.abs())
        .sum();
    for _ in 0..2000 {
        w.step(2e-6).unwrap();
    }
    assert!(
        (w.momentum() - p0).norm() <= 1e-12 * pscale,
        "dP {:?}",
        w.momentum() - p0
    );
    assert!(
        (w.angular_momentum() - l0).abs() <= 1e-12 * lscale,
        "dL {}",
        w.angular_momentum() - l0
    );
}

/// The same particles inserted in another order give bit-identical trajectories (forces are
/// accumulated by id order, not storage order).
#[test]
fn results_do_not_depend_on_storage_order() {
    let build = |order: &[u64]| {
        let cp = ContactParams {
            law: ContactLaw::Hertz,
            kn: 1e9,
            kt: 1e6,
            mu: 0.4,
            restitution: 0.6,
            tangential_damping: 1.0,
        };
        let mut s = DemSettings::new(
            cp,
            Domain {
                min: Vec2::zeros(),
                max: Vec2::new(0.1, 0.1),
            },
        );
        s.walls = Walls::all();
        s.gravity = Vec2::new(0.0, -9.81);
        let mut w = DemWorld::new(s).unwrap();
        let sq = Arc::new(Polygon::regular(4, 0.006, 0.0).unwrap());
        let st = Arc::new(Polygon::star(5, 0.007, 0.003, 0.0).unwrap());
        for &id in order {
            let i = (id - 1) % 8;
            let j = (id - 1) / 8;
            let pos = Vec2::new(
                0.008 + 0.0105 * i as f64 + 0.001 * (j % 2) as f64,
                0.008 + 0.0105 * j as f64,
            );
            let shape = if id % 3 == 0 { st.clone() } else { sq.clone() };
            w.add(
                Particle::new(id, shape, 2500.0, pos, 0.1 * id as f64)
                    .with_velocity(Vec2::new(0.05, 0.0), 1.0),
            )
            .unwrap();
        }
        for _ in 0..1500 {
            w.step(5e-6).unwrap();
        }
        w.export_state().particles
    };
    let fwd: Vec<u64> = (1..=40).collect();
    let mut shuffled = fwd.clone();
    let mut state = 12345u64;
    for i in (1..shuffled.len()).rev() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        shuffled.swap(i, (state >> 33) as usize % (i + 1));
    }
    let a = build(&fwd);
    let b = build(&shuffled);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.id, y.id);
        assert_eq!(x.pos.x.to_bits(), y.pos.x.to_bits(), "particle {}", x.id);
        assert_eq!(x.pos.y.to_bits(), y.pos.y.to_bits());
        assert_eq!(x.theta.to_bits(), y.theta.to_bits());
        assert_eq!(x.omega.to_bits(), y.omega.to_bits());
    }
}

proptest! {
    /// The cell list finds exactly the overlapping AABB pairs, in (id_a, id_b) order.
    #[test]
    fn broad_phase_matches_brute_force(
        boxes in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0.001..0.08f64, 0.001..0.08f64), 2..120),
        big in 0usize..3,
    ) {
        let mut bs: Vec<Aabb> = boxes.iter().map(|&(x, y, w, h)| Aabb { min: Vec2::new(x, y), max: Vec2::new(x + w, y + h) }).collect();
        // a few large obstacles spanning many cells
        for (k, b) in bs.iter_mut().enumerate().take(big) {
            *b = Aabb { min: Vec2::new(0.1 * k as f64, 0.0), max: Vec2::new(0.1 * k as f64 + 0.7, 0.5) };
        }
        let n = bs.len();
        let ids: Vec<u64> = (0..n as u64).map(|i| (i * 7919) % 1009 + 1000 * i).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| ids[i]);
        let sizing: Vec<bool> = (0..n).map(|i| i >= big).collect();
        let mut bp = BroadPhase::new();
        let mut out = Vec::new();
        bp.pairs(&bs, &ids, &order, &sizing, |_, _| true, &mut out);
        let want = brute_force_pairs(&bs, &ids);
        prop_assert_eq!(out, want);
    }
}

const PILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/dem_pile.toml");

/// The DEM-only pile case through the main case loader (fluid off), and its world.
fn load_pile() -> (polylbm::config::Case, DemWorld) {
    let case = polylbm::config::load_file(std::path::Path::new(PILE), &[]).unwrap();
    let w = polylbm::coupling::particles::build_world(&case).unwrap();
    (case, w)
}

/// `cases/dem_pile.toml` parses with the main schema, builds, and runs a few outer steps.
#[test]
fn pile_case_parses_and_runs() {
    let (case, mut w) = load_pile();
    assert!(!case.fluid.enabled);
    assert!(case.particles.len() >= 24);
    let est = w.time_step_estimate().unwrap();
    assert!(est.dt_max > 0.0);
    let dt = case.time.dt.unwrap();
    let n = polylbm::dem::config::run_dem_only(&mut w, 20.0 * dt, dt, 10, |_, _| {}).unwrap();
    assert_eq!(n, 20);
    // unknown keys are rejected, naming the key
    let text = std::fs::read_to_string(PILE).unwrap();
    let err = polylbm::config::load_str(
        &text.replace("\n[dem]\n", "\n[dem]\nbogus = 1\n"),
        "pile",
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("dem.bogus"), "{err}");
}

/// `cases/dem_pile.toml` run to t = 0.7 s of its 1.5 s: every particle stays in the box and the
/// pile comes to rest. The whole run's particles.csv has its last sample with a speed ≥ 1 mm/s
/// at t = 0.44 s (the impacts end at about 0.3 s), so 0.7 s leaves the pile at rest for
/// 0.26 s, and the test requires at least the last 0.15 s at rest. Criteria: kinetic energy
/// at the end < 1e-4 of the potential energy released (the original acceptance bound), the
/// largest speed < 1 mm/s (0.1 % of the ~1–2 m/s impact speeds of the fall, √(2 g h)) from
/// t = 0.55 s on, and no particle sunk into another: the largest overlap depth (area / chord
/// width) < 1/4 of the smallest circumradius. The deepest overlaps left are not loaded: the
/// hysteretic branch (e = 0.3, [`ContactParams::normal_branch`]) keeps a zero-force area
/// A₀ = (1 − e²) A_max after an impact (measured: a star–triangle contact at A = A₀, 0.9 mm,
/// 11 % of r_min), a plastic dent of the Walton–Braun model, not a stiffness failure. Prints
/// the settling time (last sample with a speed ≥ 1 mm/s), the final largest speed and overlap.
#[test]
fn pile_case_settles() {
    let (case, mut w) = load_pile();
    let dt = case.time.dt.unwrap();
    let e0 = w.energy();
    let n_sub = w.n_sub_for(dt);
    let r_min = w
        .store()
        .as_slice()
        .iter()
        .map(|p| p.radius)
        .fold(f64::INFINITY, f64::min);
    let max_speed = |w: &DemWorld| {
        w.store()
            .as_slice()
            .iter()
            .map(|p| p.vel.norm())
            .fold(0.0, f64::max)
    };
    // Contact region with the largest mean overlap depth area/width (m): (depth, key, state).
    let max_overlap = |w: &DemWorld| {
        w.pair_history()
            .iter()
            .chain(w.wall_history().iter())
            .flat_map(|(k, st)| st.iter().map(move |s| (s.area / s.width, k, *s)))
            .fold(None, |best: Option<(f64, (u64, u64), _)>, c| match best {
                Some(b) if b.0 >= c.0 => Some(b),
                _ => Some(c),
            })
    };
    let depth = |w: &DemWorld| max_overlap(w).map_or(0.0, |c| c.0);
    let v_rest = 1e-3;
    let mut last = e0;
    let mut t_settled = 0.0;
    // Shortened from the case's 1.5 s (see above); at rest from 0.44 s on in the full run.
    let (t_end, t_rest) = (0.7, 0.15);
    assert!(t_end < case.time.end);
    polylbm::dem::config::run_dem_only(&mut w, t_end, dt, 100, |s, w| {
        let v = max_speed(w);
        if v >= v_rest {
            t_settled = w.time();
        }
        if s % 1000 == 0 {
            let e = w.energy();
            println!(
                "t = {:.2} s: kinetic {:.3e} J/m, gravity {:.4e} J/m, contact {:.3e} J/m, \
                     max speed {v:.3e} m/s, max overlap {:.3e} m",
                w.time(),
                e.kinetic,
                e.gravity,
                e.contact,
                depth(w)
            );
        }
        last = w.energy();
    })
    .unwrap();
    let released = e0.gravity - last.gravity;
    let (v_end, d_end) = (max_speed(&w), depth(&w));
    let e2 = case.dem.as_ref().unwrap().restitution.powi(2);
    println!(
        "n_sub = {n_sub}, released {released:.3e} J/m, final kinetic {:.3e} J/m; settled \
         (max speed < {v_rest} m/s from then on) at t = {t_settled:.2} s; final max speed \
         {v_end:.3e} m/s, max overlap depth {d_end:.3e} m = {:.2e} of the smallest circumradius",
        last.kinetic,
        d_end / r_min
    );
    if let Some((_, key, st)) = max_overlap(&w) {
        println!(
            "deepest contact {key:?}: area {:.3e} m², A_max {:.3e} m², zero-force area \
             A0 = (1 - e²) A_max = {:.3e} m², elastic part (A - A0)/e² = {:.3e} m²",
            st.area,
            st.area_max,
            (1.0 - e2) * st.area_max,
            (st.area - (1.0 - e2) * st.area_max) / e2
        );
    }
    w.check_inside().unwrap();
    assert!(released > 0.0);
    assert!(
        last.kinetic < 1e-4 * released,
        "kinetic {} of {}",
        last.kinetic,
        released
    );
    assert!(v_end < v_rest, "max speed {v_end} m/s at the end");
    assert!(
        t_settled < t_end - t_rest,
        "moving at ≥ {v_rest} m/s until t = {t_settled} s, not at rest for the last {t_rest} s"
    );
    assert!(d_end < 0.25 * r_min, "max overlap {d_end} m");
}

#[path = "common/pile.rs"]
mod pile;

/// The settled pile of `benches/dem_pile.rs` (built in static equilibrium, see
/// tests/common/pile.rs), shortened to N = 300 (18 columns, 16 full rows and a top row of
/// 12) and run 4000 DEM steps after the bench's 50 set-up steps: it must stay at rest.
///
/// Criteria: (1) the largest speed at the end < 1 mm/s, the rest criterion of
/// `pile_case_settles`, and < ½ g t_sim / 100, a hundredth of the mean speed a particle
/// left unsupported would have over the run (t_sim = the simulated time since the pile was
/// built); (2) no contact at the Coulomb limit (the construction loads every contact
/// normally, so friction is never mobilised) at any step; (3) the contacts of the
/// construction, and only those, all the way: pair contacts 16 × 17 in the rows plus
/// 12 × 16 + 6 × 15 in the columns = 554, wall contacts 18 on the floor plus 2 × 16 on the
/// sides = 50 (the top row has 1 µm gaps).
#[test]
fn equilibrium_pile_stays_at_rest_without_sliding() {
    let (mut w, dt) = pile::pile(300);
    let t0 = w.time() - 50.0 * dt;
    let mut worst_speed: f64 = 0.0;
    for _ in 0..4000 {
        w.step(dt).unwrap();
        let st = w.stats();
        assert_eq!(st.sliding, 0, "a contact slides at t = {} s", w.time());
        assert_eq!(
            (st.pair_regions, st.wall_regions),
            (554, 50),
            "contacts changed at t = {} s",
            w.time()
        );
        let v = w
            .store()
            .as_slice()
            .iter()
            .map(|p| p.vel.norm())
            .fold(0.0, f64::max);
        worst_speed = worst_speed.max(v);
    }
    let t_sim = w.time() - t0;
    let v_end = w
        .store()
        .as_slice()
        .iter()
        .map(|p| p.vel.norm())
        .fold(0.0, f64::max);
    let free = 0.5 * pile::G * t_sim;
    println!(
        "dt = {dt:.3e} s, t_sim = {t_sim:.3e} s: final max speed {v_end:.3e} m/s (largest \
         during the run {worst_speed:.3e}), ½ g t_sim = {free:.3e} m/s"
    );
    assert!(v_end < 1e-3, "max speed {v_end} m/s at the end");
    assert!(
        v_end < 0.01 * free,
        "max speed {v_end} m/s ≥ 1 % of ½ g t_sim = {free} m/s"
    );
    w.check_inside().unwrap();
}
