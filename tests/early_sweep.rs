//! The rows swept while the DEM sub-cycles run (`ParticleCoupling::rows_out_of_reach`):
//! none of them may carry IBM force after the particles moved, and a particle that moved
//! farther than the skin into them is an error naming the row, not a silently unforced row.

mod common;

use polylbm::config::{load_file, Derived};
use polylbm::coupling::particles::{build_world, ParticleCoupling, ParticleError};
use polylbm::geometry::Vec2;
use polylbm::lbm::RowSpans;
use polylbm::parallel::Decomposition;

fn coupling() -> (ParticleCoupling, Decomposition, Derived) {
    let case = load_file(&common::case("sedimentation_18_polygons.toml"), &[]).unwrap();
    let derived = Derived::new(&case).unwrap();
    let world = build_world(&case).unwrap();
    let pc = ParticleCoupling::new(&case, &derived, world, 0, 1).unwrap();
    let decomp = Decomposition::new(derived.ny, 1, 0, false);
    (pc, decomp, derived)
}

#[test]
fn rows_out_of_reach_stay_force_free_within_the_skin_and_an_overrun_is_an_error() {
    let (mut pc, decomp, derived) = coupling();
    let mut early = Vec::new();
    pc.rows_out_of_reach(&decomp, &mut early);
    let mut near = RowSpans::default();
    pc.cells_needed(&decomp, &mut near);
    let needed = (0..decomp.ny).filter(|&y| !near.row(y).is_empty()).count();
    assert!(
        needed > 0 && !early.is_empty(),
        "the case has particles and free rows"
    );
    assert!(early.len() + needed <= decomp.ny);
    pc.check_out_of_reach(&decomp, &near, &early).unwrap();

    // Every particle moved up by just under the skin (the initial skin is h): still
    // out of reach.
    let skin = derived.h;
    let move_all = |pc: &mut ParticleCoupling, dy: f64| {
        for p in pc.world.store_mut().as_mut_slice() {
            p.pos += Vec2::new(0.0, dy);
            p.update_geometry();
        }
    };
    move_all(&mut pc, 0.99 * skin);
    pc.cells_needed(&decomp, &mut near);
    pc.check_out_of_reach(&decomp, &near, &early).unwrap();

    // Three skins further: the boxes reach rows swept as out of reach.
    move_all(&mut pc, 3.0 * skin);
    pc.cells_needed(&decomp, &mut near);
    match pc.check_out_of_reach(&decomp, &near, &early) {
        Err(e @ ParticleError::OutOfReach { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("lattice row") && msg.contains("skin"), "{msg}");
        }
        other => panic!("expected OutOfReach, got {other:?}"),
    }
}
