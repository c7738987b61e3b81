//! The cells the DEM of a step can make needed (`ParticleCoupling::cells_maybe_needed`,
//! known before the sub-cycles: the rows outside it are swept while they run): the cells
//! needed after the particles moved by less than the skin lie inside it, and a particle
//! that moved farther is an error naming the row, not a silently unforced cell.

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

fn move_all(pc: &mut ParticleCoupling, d: Vec2) {
    for p in pc.world.store_mut().as_mut_slice() {
        p.pos += d;
        p.update_geometry();
    }
}

#[test]
fn cells_needed_after_moves_within_the_skin_stay_inside_and_an_overrun_is_an_error() {
    let (mut pc, decomp, derived) = coupling();
    let mut maybe = RowSpans::default();
    pc.cells_maybe_needed(&decomp, &mut maybe);
    let mut near = RowSpans::default();
    pc.cells_needed(&decomp, &mut near);
    let free = (0..decomp.ny).filter(|&y| maybe.row(y).is_empty()).count();
    assert!(
        near.cells() > 0 && free > 0,
        "the case has particles and free rows"
    );
    assert!(maybe.cells() > near.cells(), "the widened set is larger");
    pc.check_within_reach(&decomp, &near, &maybe).unwrap();

    // Every particle moved by just under the skin (the initial skin is h), diagonally:
    // still inside, in x as in y.
    let skin = derived.h;
    move_all(&mut pc, Vec2::new(0.7, 0.7) * skin);
    pc.cells_needed(&decomp, &mut near);
    pc.check_within_reach(&decomp, &near, &maybe).unwrap();

    // Three skins further up: cells outside, an error naming a row.
    move_all(&mut pc, Vec2::new(0.0, 3.0 * skin));
    pc.cells_needed(&decomp, &mut near);
    match pc.check_within_reach(&decomp, &near, &maybe) {
        Err(e @ ParticleError::OutOfReach { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("lattice row") && msg.contains("skin"), "{msg}");
        }
        other => panic!("expected OutOfReach, got {other:?}"),
    }
}
