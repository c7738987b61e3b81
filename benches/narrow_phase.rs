//! Narrow phase: overlap regions of two overlapping 10-vertex concave polygons (5-tip stars),
//! polylbm's clipper against i_overlay's intersection of the same pair.
//!
//! Run: `cargo bench --bench narrow_phase`.

use criterion::{criterion_group, criterion_main, Criterion};
use i_overlay::core::fill_rule::FillRule;
use i_overlay::core::overlay_rule::OverlayRule;
use i_overlay::float::single::SingleFloatOverlay;
use polylbm::geometry::{
    halfplane_overlaps_ccw_into, halfplane_overlaps_into, polygon_overlaps,
    polygon_overlaps_ccw_into, polygon_overlaps_into, OverlapScratch, Polygon, Vec2,
};
use std::hint::black_box;

fn pair() -> (Vec<Vec2>, Vec<Vec2>) {
    let a = Polygon::star(5, 1.0e-3, 0.5e-3, 0.1).unwrap();
    let b = Polygon::star(5, 0.9e-3, 0.45e-3, 0.5).unwrap();
    (
        a.world_vertices(Vec2::new(0.010, 0.020), 0.3),
        b.world_vertices(Vec2::new(0.0113, 0.0206), 1.1),
    )
}

fn bench(c: &mut Criterion) {
    let (a, b) = pair();
    let regions = polygon_overlaps(&a, &b);
    assert!(!regions.is_empty());
    eprintln!(
        "pair: {} region(s), areas {:?} m²",
        regions.len(),
        regions.iter().map(|r| r.area).collect::<Vec<_>>()
    );
    let mut scratch = OverlapScratch::new();
    let mut out = Vec::new();
    c.bench_function("polylbm polygon_overlaps_into (10v concave pair)", |bch| {
        bch.iter(|| {
            polygon_overlaps_into(black_box(&a), black_box(&b), &mut scratch, &mut out);
            black_box(out.len())
        })
    });
    c.bench_function(
        "polylbm polygon_overlaps_ccw_into (10v concave pair, the DEM's call)",
        |bch| {
            bch.iter(|| {
                polygon_overlaps_ccw_into(black_box(&a), black_box(&b), &mut scratch, &mut out);
                black_box(out.len())
            })
        },
    );
    // A resting pile's contact: two 10-gons of radius 1 mm pressed 10 µm into each other
    // (a small overlap box: the culled crossing search tests a few edge pairs).
    let ga = Polygon::regular(10, 1.0e-3, 0.1).unwrap();
    let gb = Polygon::regular(10, 1.0e-3, 0.4).unwrap();
    let sa_ = ga.world_vertices(Vec2::new(0.010, 0.020), 0.0);
    let sb_ = gb.world_vertices(Vec2::new(0.010 + 1.895e-3, 0.0201), 0.0);
    assert!(!polygon_overlaps(&sa_, &sb_).is_empty());
    c.bench_function(
        "polylbm polygon_overlaps_ccw_into (10-gons, shallow contact)",
        |bch| {
            bch.iter(|| {
                polygon_overlaps_ccw_into(black_box(&sa_), black_box(&sb_), &mut scratch, &mut out);
                black_box(out.len())
            })
        },
    );
    c.bench_function("polylbm polygon_overlaps (allocating)", |bch| {
        bch.iter(|| black_box(polygon_overlaps(black_box(&a), black_box(&b))))
    });
    let far: Vec<Vec2> = b.iter().map(|p| p + Vec2::new(0.01, 0.0)).collect();
    c.bench_function("polylbm polygon_overlaps_into (AABB reject)", |bch| {
        bch.iter(|| {
            polygon_overlaps_into(black_box(&a), black_box(&far), &mut scratch, &mut out);
            black_box(out.len())
        })
    });
    c.bench_function("polylbm halfplane_overlaps_into (10v concave)", |bch| {
        let p = Vec2::new(0.0, 0.0196);
        let n = Vec2::new(0.0, 1.0);
        bch.iter(|| {
            halfplane_overlaps_into(black_box(&a), p, n, &mut scratch, &mut out);
            black_box(out.len())
        })
    });
    c.bench_function(
        "polylbm halfplane_overlaps_ccw_into (10v concave, the DEM's call)",
        |bch| {
            let p = Vec2::new(0.0, 0.0196);
            let n = Vec2::new(0.0, 1.0);
            bch.iter(|| {
                halfplane_overlaps_ccw_into(black_box(&a), p, n, &mut scratch, &mut out);
                black_box(out.len())
            })
        },
    );
    let sa: Vec<[f64; 2]> = a.iter().map(|p| [p.x, p.y]).collect();
    let sb: Vec<[f64; 2]> = b.iter().map(|p| [p.x, p.y]).collect();
    c.bench_function("i_overlay intersect (f64, default i32 grid)", |bch| {
        bch.iter(|| {
            black_box(black_box(&sa).overlay(
                black_box(&sb),
                OverlayRule::Intersect,
                FillRule::NonZero,
            ))
        })
    });
    c.bench_function("i_overlay intersect (f64, i64 grid)", |bch| {
        bch.iter(|| {
            black_box(black_box(&sa).overlay_as::<i64>(
                black_box(&sb),
                OverlayRule::Intersect,
                FillRule::NonZero,
            ))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
