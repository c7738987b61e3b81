//! Sub-cycling only the particles that can touch (`DemWorld::activity` +
//! `DemWorld::advance_adaptive`, the coupled runs' DEM integrator): where every particle is
//! flagged it is the full sub-cycled scheme to the last bit; a free particle's single step
//! of Δt equals n_sub short steps of a constant force up to rounding; a pair approaching
//! each other is flagged before it touches.

use std::sync::Arc;

use polylbm::dem::world::DemSettings;
use polylbm::dem::{ContactLaw, ContactParams, DemWorld, Domain, Particle, Walls};
use polylbm::geometry::{Polygon, Vec2};

fn world(bodies: &[(Vec2, Vec2)]) -> DemWorld {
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
    s.gravity = Vec2::new(0.0, -9.81);
    s.n_sub = Some(50);
    let mut w = DemWorld::new(s).unwrap();
    let shape = Arc::new(Polygon::regular(6, 0.005, 0.0).unwrap());
    for (k, (pos, vel)) in bodies.iter().enumerate() {
        let p =
            Particle::new(k as u64 + 1, shape.clone(), 2000.0, *pos, 0.0).with_velocity(*vel, 0.0);
        w.add(p).unwrap();
    }
    w
}

fn states(w: &DemWorld) -> Vec<u64> {
    let mut v: Vec<_> = w.store().as_slice().iter().collect();
    v.sort_by_key(|p| p.id);
    v.iter()
        .flat_map(|p| [p.pos.x, p.pos.y, p.theta, p.vel.x, p.vel.y, p.omega])
        .map(f64::to_bits)
        .collect()
}

#[test]
fn all_flagged_is_the_full_scheme_bit_for_bit() {
    // Two hexagons colliding head-on: every LBM step sub-cycles both.
    let bodies = [
        (Vec2::new(0.040, 0.05), Vec2::new(0.5, 0.0)),
        (Vec2::new(0.0505, 0.05), Vec2::new(-0.5, 0.0)),
    ];
    let (mut a, mut b) = (world(&bodies), world(&bodies));
    let dt = 1e-4;
    let mut touched = false;
    for _ in 0..40 {
        a.advance(dt).unwrap();
        let flags = vec![true; b.store().len()];
        b.advance_adaptive(dt, flags.into(), true, &mut |_| {})
            .unwrap();
        touched |= !a.pair_history().is_empty();
        assert_eq!(states(&a), states(&b));
    }
    assert!(touched, "the pair never collided: the test proves nothing");
}

#[test]
fn a_free_particle_takes_one_exact_step() {
    let bodies = [(Vec2::new(0.05, 0.05), Vec2::new(0.01, 0.02))];
    let (mut a, mut b) = (world(&bodies), world(&bodies));
    let dt = 1e-3;
    for _ in 0..20 {
        a.advance(dt).unwrap();
        let flags = b.activity(1e-3);
        assert_eq!(flags, vec![false], "far from everything: not flagged");
        b.advance_adaptive(dt, flags.into(), false, &mut |_| {})
            .unwrap();
    }
    let (pa, pb) = (&a.store().as_slice()[0], &b.store().as_slice()[0]);
    assert!(
        (pa.pos - pb.pos).norm() < 1e-13,
        "{:?} vs {:?}",
        pa.pos,
        pb.pos
    );
    assert!(
        (pa.vel - pb.vel).norm() < 1e-13,
        "{:?} vs {:?}",
        pa.vel,
        pb.vel
    );
    assert!(pa.vel.y < 0.02 - 0.15, "gravity acted: {:?}", pa.vel);
}

#[test]
fn activity_flags_pairs_within_two_skins_and_walls_within_one() {
    // Hexagons of circumradius 5 mm, vertex-to-vertex along x: gap = distance − 10 mm.
    let gap = 1.5e-3;
    let w0 = world(&[
        (Vec2::new(0.03, 0.05), Vec2::zeros()),
        (Vec2::new(0.04 + gap, 0.05), Vec2::zeros()),
    ]);
    let mut w = w0.clone();
    assert_eq!(w.activity(0.8e-3), vec![true, true]);
    assert_eq!(w.activity(0.7e-3), vec![false, false]);
    // The pair that made them active is listed (ids in order), and only that pair: the
    // parallel layer sends sub-step updates to the owners of listed partners alone.
    let ids: Vec<u64> = w.store().as_slice().iter().map(|p| p.id).collect();
    let (lo, hi) = (ids[0].min(ids[1]), ids[0].max(ids[1]));
    assert_eq!(w.activity_pairs(0.8e-3).near, vec![(lo, hi)]);
    assert!(w.activity_pairs(0.7e-3).near.is_empty());
    // A wall: lowest vertex 2 mm above the bottom (hexagon with a vertex down at θ = −π/2).
    let mut near = world(&[(Vec2::new(0.05, 0.0070), Vec2::zeros())]);
    let low = near.store().as_slice()[0]
        .world_vertices
        .iter()
        .map(|v| v.y)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(near.activity(low + 1e-6), vec![true]);
    // Active by a wall: no pair.
    assert!(near.activity_pairs(low + 1e-6).near.is_empty());
    assert_eq!(near.activity(low - 1e-6), vec![false]);
}

#[test]
fn separation_bound_skips_only_what_cannot_touch_bit_for_bit() {
    // Two hexagons 0.55 mm apart closing at 1 m/s (they touch in the middle of the sixth
    // step, so a bound that ignored the motion would miss the contact), a
    // third falling onto the floor. `a` gets the pair separations of `activity_pairs`, so
    // its sub-steps skip the clipping of a pair until its vertices may have closed the gap;
    // `b` gets the flags alone and clips every candidate pair. The skin is the coupling's
    // rule, 3 v_max Δt.
    let bodies = [
        (Vec2::new(0.040, 0.05), Vec2::new(0.5, 0.0)),
        (Vec2::new(0.05055, 0.05), Vec2::new(-0.5, 0.0)),
        (Vec2::new(0.08, 0.0052), Vec2::new(0.0, -0.2)),
    ];
    let (mut a, mut b) = (world(&bodies), world(&bodies));
    let dt = 1e-4;
    let skin = 3.0 * 0.5 * dt;
    let (mut flagged_apart, mut touched) = (false, false);
    for _ in 0..40 {
        let act = a.activity_pairs(skin);
        let flags = b.activity(skin);
        assert_eq!(act.flags, flags);
        let near = !act.near.is_empty();
        a.advance_adaptive(dt, act, true, &mut |_| {}).unwrap();
        b.advance_adaptive(dt, flags.into(), true, &mut |_| {})
            .unwrap();
        flagged_apart |= near && a.pair_history().is_empty();
        touched |= !a.pair_history().is_empty();
        assert_eq!(states(&a), states(&b));
    }
    assert!(
        flagged_apart,
        "no step sub-cycled the pair before contact: the bound was never used"
    );
    assert!(touched, "the pair never collided: the test proves nothing");
}
