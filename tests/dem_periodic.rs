//! Contacts through a periodic face: the pair force is that of the same pair shifted into
//! the interior (to round-off), an elastic collision through the face conserves energy as
//! one in the interior does, and a frictional contact that carries its tangential spring
//! while a centroid is wrapped across the face moves the bodies as the interior pair does.

use std::sync::Arc;

use polylbm::dem::world::DemSettings;
use polylbm::dem::{ContactLaw, ContactParams, DemWorld, Domain, Particle, Periodic, Walls};
use polylbm::geometry::{Polygon, Vec2};

/// Domain [0, 0.1]² m, periodic along y (and x if `px`), no walls; hexagons of radius 1 cm.
fn world(friction: bool, px: bool) -> DemWorld {
    let cp = ContactParams {
        law: ContactLaw::Hertz,
        kn: 1e9,
        kt: if friction { 1e6 } else { 0.0 },
        mu: if friction { 0.3 } else { 0.0 },
        restitution: 1.0,
        tangential_damping: if friction { 0.0 } else { 1.0 },
    };
    let mut s = DemSettings::new(
        cp,
        Domain {
            min: Vec2::new(0.0, 0.0),
            max: Vec2::new(0.1, 0.1),
        },
    );
    s.walls = Walls::none();
    let mut w = DemWorld::new(s).unwrap();
    w.set_periodic(Periodic { x: px, y: true }).unwrap();
    w
}

fn hexagon() -> Arc<Polygon> {
    Arc::new(Polygon::regular(6, 0.01, 0.0).unwrap())
}

fn add(w: &mut DemWorld, id: u64, pos: Vec2, theta: f64, vel: Vec2, omega: f64) {
    let p = Particle::new(id, hexagon(), 1000.0, pos, theta).with_velocity(vel, omega);
    w.add(p).unwrap();
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * scale
}

#[test]
fn pair_force_through_the_face_is_the_interior_pair_force() {
    // Particle 1 just above y = 0, particle 2 just below y = 0.1: 1.7 cm apart through the
    // face (overlapping, radius 1 cm each). The interior pair is the same shifted by 5 cm.
    for px in [false, true] {
        let mut face = world(false, px);
        add(
            &mut face,
            1,
            Vec2::new(0.050, 0.008),
            0.1,
            Vec2::zeros(),
            0.0,
        );
        add(
            &mut face,
            2,
            Vec2::new(0.053, 0.0912),
            0.4,
            Vec2::zeros(),
            0.0,
        );
        let mut inner = world(false, px);
        add(
            &mut inner,
            1,
            Vec2::new(0.050, 0.058),
            0.1,
            Vec2::zeros(),
            0.0,
        );
        add(
            &mut inner,
            2,
            Vec2::new(0.053, 0.0412),
            0.4,
            Vec2::zeros(),
            0.0,
        );
        face.compute_forces(0.0);
        inner.compute_forces(0.0);
        assert_eq!(face.stats().pair_regions, 1);
        assert_eq!(inner.stats().pair_regions, 1);
        for id in [1, 2] {
            let (f, i) = (face.particle(id).unwrap(), inner.particle(id).unwrap());
            let scale = i.contact_force.norm();
            assert!(scale > 0.0);
            assert!(close(f.contact_force.x, i.contact_force.x, scale));
            assert!(close(f.contact_force.y, i.contact_force.y, scale));
            assert!(close(f.contact_torque, i.contact_torque, scale * 0.01));
        }
        // Action = reaction through the face, and particle 1 is pushed up (away from 2).
        let (a, b) = (face.particle(1).unwrap(), face.particle(2).unwrap());
        assert_eq!(a.contact_force, -b.contact_force);
        assert!(a.contact_force.y > 0.0);
        assert!(close(
            face.energy().contact,
            inner.energy().contact,
            inner.energy().contact
        ));
    }
}

/// Run two bodies until `t_end` s with step `dt`; returns (max |ΔE|/E₀, final world).
fn collide(mut w: DemWorld, dt: f64, t_end: f64) -> (f64, DemWorld) {
    w.compute_forces(0.0);
    let e0 = w.energy().total();
    let mut err = 0.0_f64;
    for _ in 0..(t_end / dt).round() as usize {
        w.step(dt).unwrap();
        err = err.max((w.energy().total() - e0).abs() / e0);
        for p in w.store().as_slice() {
            assert!((0.0..0.1).contains(&p.pos.y), "wrapped into [0, L)");
        }
    }
    assert_eq!(w.energy().contact, 0.0, "the bodies separate by t_end");
    (err, w)
}

#[test]
fn elastic_collision_through_the_face_conserves_energy_as_in_the_interior() {
    // Head-on (slightly oblique, spinning) at 0.2 m/s relative; particle 2 crosses the
    // face y = 0.1 → 0 on its way to particle 1 and back.
    let (dt, t_end) = (1e-6, 0.08);
    let mut face = world(false, false);
    add(
        &mut face,
        1,
        Vec2::new(0.050, 0.012),
        0.1,
        Vec2::new(0.0, -0.1),
        0.0,
    );
    add(
        &mut face,
        2,
        Vec2::new(0.054, 0.088),
        0.4,
        Vec2::new(0.0, 0.1),
        2.0,
    );
    let mut inner = world(false, false);
    add(
        &mut inner,
        1,
        Vec2::new(0.050, 0.062),
        0.1,
        Vec2::new(0.0, -0.1),
        0.0,
    );
    add(
        &mut inner,
        2,
        Vec2::new(0.054, 0.038),
        0.4,
        Vec2::new(0.0, 0.1),
        2.0,
    );
    let (err_face, face) = collide(face, dt, t_end);
    let (err_inner, inner) = collide(inner, dt, t_end);
    assert!(err_inner < 1e-6, "interior |ΔE|/E = {err_inner:.3e}");
    assert!(
        err_face < 1e-6 && (err_face - err_inner).abs() < 1e-9,
        "through the face |ΔE|/E = {err_face:.3e}, interior {err_inner:.3e}"
    );
    // They bounced: same velocities as the interior pair.
    for id in [1, 2] {
        let (f, i) = (face.particle(id).unwrap(), inner.particle(id).unwrap());
        assert!(f.vel.y * [-0.1, 0.1][id as usize - 1] < 0.0, "reversed");
        assert!(close(f.vel.x, i.vel.x, 0.1) && close(f.vel.y, i.vel.y, 0.1));
        assert!(close(f.omega, i.omega, 10.0));
    }
}

#[test]
fn frictional_contact_keeps_its_history_when_a_centroid_wraps() {
    // A frictional sliding contact; particle 1's centroid crosses y = 0 (and is wrapped to
    // y ≈ 0.1) while the contact lasts, so the spring must follow the wrapped geometry.
    // The motion must equal the interior pair's (shifted by 5 cm) to round-off.
    let (dt, t_end): (f64, f64) = (1e-6, 0.02);
    let run = |shift: f64| {
        let mut w = world(true, true);
        // Side by side, slightly overlapping, sliding past each other along y; 1 is 1 µm
        // above the face and moves down through it.
        // Flat faces towards each other (θ = 30°), 10 µm of overlap.
        let th = std::f64::consts::FRAC_PI_6;
        add(
            &mut w,
            1,
            Vec2::new(0.05, 1e-6 + shift),
            th,
            Vec2::new(0.0, -0.1),
            0.0,
        );
        add(
            &mut w,
            2,
            Vec2::new(0.06731, 1e-6 + shift),
            th,
            Vec2::new(0.0, 0.1),
            0.0,
        );
        w.compute_forces(0.0);
        let mut wrapped = false;
        let mut sliding_or_stuck = 0usize;
        let mut y_old = w.particle(1).unwrap().pos.y;
        let mut touching = false;
        for _ in 0..(t_end / dt).round() as usize {
            w.step(dt).unwrap();
            let y = w.particle(1).unwrap().pos.y;
            let now = w.stats().pair_regions > 0;
            // In contact on both sides of the step in which the centroid was wrapped.
            wrapped |= touching && now && (y - y_old).abs() > 0.05;
            touching = now;
            y_old = y;
            sliding_or_stuck += w.pair_history().iter().count();
        }
        (w, wrapped, sliding_or_stuck)
    };
    let (face, wrapped, steps_in_contact) = run(0.0);
    let (inner, _, steps_inner) = run(0.05);
    assert!(wrapped, "particle 1 wraps while in contact");
    assert_eq!(steps_in_contact, steps_inner);
    assert!(steps_in_contact > 10);
    for id in [1, 2] {
        let (f, i) = (face.particle(id).unwrap(), inner.particle(id).unwrap());
        assert!(
            close(f.vel.x, i.vel.x, 0.1) && close(f.vel.y, i.vel.y, 0.1),
            "particle {id}: {:?} vs {:?}",
            f.vel,
            i.vel
        );
        assert!(close(f.omega, i.omega, 10.0), "{} vs {}", f.omega, i.omega);
        assert!(f.omega.abs() > 1e-3, "friction spun it up: {}", f.omega);
    }
}

#[test]
fn a_particle_not_shorter_than_half_a_period_is_rejected() {
    // Period 0.1 m; a hexagon of radius 3 cm is 5.2 cm tall: two images could touch it.
    let mut w = world(false, false);
    let big = Arc::new(Polygon::regular(6, 0.03, 0.0).unwrap());
    let e = w
        .add(Particle::new(1, big, 1000.0, Vec2::new(0.05, 0.05), 0.0))
        .unwrap_err();
    assert!(e.to_string().contains("half the periodic length"), "{e}");
    // A centroid given outside [0, L) along the periodic axis is wrapped in.
    add(&mut w, 2, Vec2::new(0.05, -0.01), 0.0, Vec2::zeros(), 0.0);
    assert!((w.particle(2).unwrap().pos.y - 0.09).abs() < 1e-15);
}
