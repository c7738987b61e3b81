//! Cost per DEM step of a settled, contacting pile of N polygons (N = 10²…10⁴), criterion.
//!
//! Each pile is built directly in static equilibrium (no settling run, which would take
//! minutes at 10⁴ particles): a lattice-aligned checkerboard of regular octagons and regular
//! dodecagons, both s = 1 cm across the flats and with flats on the axes, in an even number
//! (~√N) of columns between a floor and two side walls, every lattice neighbour pair in
//! flat-on-flat contact. Same-shape diagonal neighbours are far apart (1.41 s between centres
//! against 1.08 s for two octagon diagonal flats, 1.04 s for two dodecagon vertices), so all
//! contacts are face contacts. The overlap δ of each contact is solved from the load it must
//! carry with the Hertz law F = k_n A^{1/2} d (paper Eq. 5) and the exact region of a flat
//! contact ([`flat_force`]): the weight of the column above for the vertical contacts, a
//! uniform lateral pre-load (10 × the particle weight) for the row contacts and the side walls.
//! Dodecagons get the octagons' mass (density scaled by the area ratio), so every column carries
//! the same loads and the two lateral forces on a particle are collinear (no torque). The pile
//! starts at rest and contacting and stays so: 4 face contacts per particle (2 pair contacts
//! per particle, plus the walls), whatever N. An incomplete top row gets no lateral pre-load
//! (1 µm gaps; it would otherwise be pushed out of the row).
//!
//! Reported (stdout, for the report): µs per particle per step (best of 9 batches of about
//! 10⁵ particle-steps each, to reject the noise of a shared machine), pair and wall contact
//! regions, sliding contacts and the largest speed after the timed steps (settled: ≪ 1 mm/s;
//! asserted, on N = 300, by `equilibrium_pile_stays_at_rest_without_sliding` in
//! tests/dem_contact.rs, which builds the pile with the same code, tests/common/pile.rs).
//! Criterion times one step per N (throughput = N elements). `cargo bench --bench dem_pile`.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use polylbm::dem::DemWorld;

#[path = "../tests/common/pile.rs"]
mod pile;
use pile::pile;

fn max_speed(w: &DemWorld) -> f64 {
    w.store()
        .as_slice()
        .iter()
        .map(|p| p.vel.norm())
        .fold(0.0, f64::max)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("dem_pile_step");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let mut per_particle = Vec::new();
    for n in [100usize, 300, 1000, 3000, 10_000] {
        let (mut w, dt) = pile(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| w.step(dt).unwrap())
        });
        // Per-particle figure, printed for the report: best of 9 batches of ~10⁵
        // particle-steps (the machine is shared; the least disturbed batch is the minimum).
        let reps = (100_000 / n).max(10);
        let mut per = f64::INFINITY;
        for _ in 0..9 {
            let t0 = Instant::now();
            for _ in 0..reps {
                w.step(dt).unwrap();
            }
            per = per.min(t0.elapsed().as_secs_f64() / reps as f64);
        }
        let st = w.stats();
        let us = per * 1e6 / n as f64;
        per_particle.push((n, us));
        println!(
            "N = {n}: {:.3} ms/step, {us:.3} µs per particle per step; {} pair + {} wall \
             contact regions ({:.2} per particle), {} sliding; max speed {:.2e} m/s after {} \
             steps of {dt:.2e} s",
            per * 1e3,
            st.pair_regions,
            st.wall_regions,
            (2 * st.pair_regions + st.wall_regions) as f64 / n as f64,
            st.sliding,
            max_speed(&w),
            w.steps()
        );
    }
    g.finish();
    let at = |n| per_particle.iter().find(|e| e.0 == n).map(|e| e.1).unwrap();
    println!(
        "per-particle cost ratio N = 10⁴ / N = 10³: {:.3}",
        at(10_000) / at(1000)
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
