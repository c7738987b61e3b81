//! The overlap schedule of a coupled step: which rows of the stream–collide sweep run
//! while this rank waits for the DEM, for its IBM partners or for the loads, and which
//! after. The rows without IBM force do not depend on the particles, so they can be swept
//! at any point of the step once the halo is filled:
//!
//! * rows out of every particle's reach whatever the sub-cycles do (`early`) are swept
//!   beside the DEM ([`OverlapSchedule::during_dem`]);
//! * the other force-free rows (`free`) beside the forcing
//!   ([`OverlapSchedule::during_forcing`]) and while the loads are exchanged
//!   ([`OverlapSchedule::during_loads`]), the rest after ([`OverlapSchedule::sweep_rest`]);
//! * the rows with force (`forced`) right after the forcing
//!   ([`OverlapSchedule::sweep_forced`]), forming the next step's ρ/u* near the particles
//!   on the way with one thread ([`crate::lbm::NextMoments`]).
//!
//! With more than one thread a pool thread sweeps beside the DEM or the forcing as many
//! rows as it got through in the last step's time of that work
//! ([`FluidSlab::sweep_rows_beside`]); with one thread the rows go in groups of
//! [`IDLE_ROWS`] while waiting for MPI partners. Timing decides only the grouping of the
//! rows, never the bits: every row is swept exactly once per step with the same
//! operations, so the result equals one sweep of all rows.

use std::time::Instant;

use super::FluidSlab;
use crate::lbm::{macroscopic::FieldsMut, NextMoments, RowSpans};

/// Rows swept per call of the idle work while waiting for IBM partners (a few µs each).
pub const IDLE_ROWS: usize = 8;

/// The DEM of a step takes at least this long (s) before rows are swept beside it: below,
/// handing the rows to a pool thread costs more than it saves (particles far apart).
pub const BESIDE_DEM_MIN_S: f64 = 1e-4;

/// Idle work for a wait inside another stage (see [`OverlapSchedule`]): returns false
/// when there is none left.
pub type Idle<'a> = &'a mut dyn FnMut() -> bool;

/// How many of `available` rows a pool thread should sweep beside the next step's work of
/// the same kind: it swept `rows` in `sweep_s` s beside `work_s` s of work this step, so
/// as many as it sweeps in `work_s`, less 10 % (half of them when nothing was measured).
fn beside_share(rows: usize, sweep_s: f64, work_s: f64, available: usize) -> usize {
    if rows > 0 && sweep_s > 0.0 {
        ((rows as f64 / sweep_s * work_s * 0.9) as usize).min(available)
    } else {
        available / 2
    }
}

/// The idle work of a coupled step: sweep the next [`IDLE_ROWS`] of the force-free rows
/// `free` after the first `done`, adding the time to `spent` s; false when none are left.
fn sweep_some(slab: &mut FluidSlab, free: &[usize], done: &mut usize, spent: &mut f64) -> bool {
    if *done == free.len() {
        return false;
    }
    let t = Instant::now();
    let end = (*done + IDLE_ROWS).min(free.len());
    slab.sweep_rows(&free[*done..end]);
    *done = end;
    *spent += t.elapsed().as_secs_f64();
    true
}

/// The row schedule of the coupled steps, with what it learned from the last step (the
/// shares swept beside the DEM and the forcing) and the buffers it passes between the
/// stages (the force field, the ρ/u* formed by the last sweep).
#[derive(Default)]
pub struct OverlapSchedule {
    /// The cells any particle may need this step ([`super::particles::ParticleCoupling::cells_maybe_needed`]).
    maybe: RowSpans,
    /// Own rows out of every particle's reach whatever the sub-cycles do.
    early: Vec<usize>,
    /// How many of `early` were swept beside the DEM.
    early_done: usize,
    /// Own rows without / with IBM force this step (the early ones excluded).
    free: Vec<usize>,
    forced: Vec<usize>,
    /// How many of `free` have been swept.
    free_done: usize,
    /// Seconds this thread swept inside the forcing and loads stages this step.
    idle_s: f64,
    /// Free rows the pool sweeps beside the forcing (with more than one thread).
    beside_rows: usize,
    /// Early rows the pool sweeps beside the DEM (likewise).
    beside_dem: usize,
    /// The DEM's wall time in the last step, s.
    last_dem_s: f64,
    /// The force field's buffers between the forcing and the sweep, which zeroes them where
    /// it used them: they come back to the forcing all zero (or, at the first step, empty),
    /// so it need not clear them.
    force_buf: (Vec<f64>, Vec<f64>),
    /// The next step's ρ/u* near the particles that the sweep of the forced rows formed
    /// (`NextMoments`, one thread): its spans and rows, valid for the next step only and
    /// while the row split stays.
    formed_spans: RowSpans,
    formed_rows: Vec<bool>,
    formed_valid: bool,
    /// Rows flagged while sorting (scratch).
    swept: Vec<bool>,
}

impl OverlapSchedule {
    /// A schedule with nothing learned yet.
    pub fn new() -> Self {
        Self {
            beside_rows: usize::MAX,
            ..Default::default()
        }
    }

    /// Where [`super::particles::ParticleCoupling::cells_maybe_needed`] writes this step's
    /// reach of the particles; then [`plan_early`](Self::plan_early).
    pub fn maybe_mut(&mut self) -> &mut RowSpans {
        &mut self.maybe
    }

    /// The reach written through [`maybe_mut`](Self::maybe_mut).
    pub fn maybe(&self) -> &RowSpans {
        &self.maybe
    }

    /// The rows of the `ny` own rows out of every particle's reach this step.
    pub fn plan_early(&mut self, ny: usize) {
        self.early.clear();
        let maybe = &self.maybe;
        self.early
            .extend((0..ny).filter(|&y| maybe.row(y).is_empty()));
    }

    /// Run the DEM (`dem`, given the idle work for its waits) with early rows swept beside
    /// it: on a pool thread, as many as it got through in the last step's DEM time, when
    /// there are threads to spare and the DEM is long enough (a resting pile's sub-cycles
    /// take several times a sweep), else in groups while the DEM waits for the ghosts.
    /// Returns what `dem` returns and the seconds this thread spent sweeping.
    pub fn during_dem<R>(&mut self, slab: &mut FluidSlab, dem: impl FnOnce(Idle) -> R) -> (R, f64) {
        let (mut early_done, mut early_s) = (0, 0.0);
        let r;
        if rayon::current_num_threads() > 1 && self.last_dem_s > BESIDE_DEM_MIN_S {
            early_done = self.beside_dem.min(self.early.len());
            let t = Instant::now();
            let mut work_s = 0.0;
            let (out, sweep_s) = slab.sweep_rows_beside(&self.early[..early_done], || {
                let out = dem(&mut || false);
                work_s = t.elapsed().as_secs_f64();
                out
            });
            r = out;
            early_s = t.elapsed().as_secs_f64() - work_s;
            self.last_dem_s = work_s;
            self.beside_dem = beside_share(early_done, sweep_s, work_s, self.early.len());
        } else {
            let t = Instant::now();
            let early = &self.early;
            let mut idle = || sweep_some(slab, early, &mut early_done, &mut early_s);
            r = dem(&mut idle);
            self.last_dem_s = t.elapsed().as_secs_f64() - early_s;
        }
        self.early_done = early_done;
        (r, early_s)
    }

    /// Sort the `ny` own rows not swept yet into free and forced ones by this step's
    /// cells with IBM force `near`.
    pub fn sort_rows(&mut self, near: &RowSpans, ny: usize) {
        self.swept.clear();
        self.swept.resize(ny, false);
        for &y in &self.early[..self.early_done] {
            self.swept[y] = true;
        }
        self.free.clear();
        self.forced.clear();
        for (y, &done_early) in self.swept.iter().enumerate() {
            match (near.row(y).is_empty(), done_early) {
                (true, false) => self.free.push(y),
                (true, true) => {}
                (false, _) => self.forced.push(y),
            }
        }
        self.free_done = 0;
        self.idle_s = 0.0;
    }

    /// The ρ/u* the last sweep formed for this step ([`FluidSlab::fields_into`]'s
    /// `formed`), once: the formed cells are stale after this step's sweep.
    pub fn take_formed(&mut self) -> Option<(&RowSpans, &[bool])> {
        let valid = std::mem::take(&mut self.formed_valid);
        valid.then_some((&self.formed_spans, &self.formed_rows[..]))
    }

    /// Forget the formed ρ/u* (the row split changed).
    pub fn invalidate_formed(&mut self) {
        self.formed_valid = false;
    }

    /// Run the forcing (`forcing`, given the force buffers, whether they are all zero, and
    /// the idle work for its waits) with free rows swept beside it: on a pool thread, as
    /// many as it got through in the last step's forcing time (handing it all the free
    /// rows left this thread idle for most of them: 0.41–0.65 ms for the sweep beside a
    /// 0.18–0.29 ms forcing, 200 × 800), or with one thread in groups while the forcing
    /// waits for IBM partners. Then the force field goes to the slab, with its cells
    /// `near` ([`take_back`](Self::take_back) returns both after the sweep).
    pub fn during_forcing<E>(
        &mut self,
        slab: &mut FluidSlab,
        near: &mut RowSpans,
        forcing: impl FnOnce(&mut (Vec<f64>, Vec<f64>), bool, Idle) -> Result<(), E>,
    ) -> Result<(), E> {
        let zeroed = slab.clear_force;
        let buf = &mut self.force_buf;
        if rayon::current_num_threads() > 1 {
            let done = self.beside_rows.min(self.free.len());
            let t = Instant::now();
            let mut work_s = 0.0;
            let (r, sweep_s) = slab.sweep_rows_beside(&self.free[..done], || {
                let r = forcing(buf, zeroed, &mut || false);
                work_s = t.elapsed().as_secs_f64();
                r
            });
            r?;
            self.free_done = done;
            self.beside_rows = beside_share(done, sweep_s, work_s, self.free.len());
        } else {
            let (free, done, idle_s) = (&self.free, &mut self.free_done, &mut self.idle_s);
            let mut idle = || sweep_some(slab, free, done, idle_s);
            forcing(buf, zeroed, &mut idle)?;
        }
        slab.force_field = Some(std::mem::take(&mut self.force_buf));
        slab.force_near = Some(std::mem::take(near));
        Ok(())
    }

    /// Sweep the rows with force, right after the forcing: the forcing and this sweep are
    /// one stretch of work between two synchronisations, so one rank's larger forcing and
    /// another's larger sweep even out. With one thread the sweep also forms the next
    /// step's ρ/u* of these rows into the IBM windows (`windows`, called then only) on the
    /// way, in cache now.
    pub fn sweep_forced<'w>(
        &mut self,
        slab: &mut FluidSlab,
        ny: usize,
        windows: impl FnOnce() -> (usize, FieldsMut<'w>),
    ) {
        let t = Instant::now();
        // A sponge changes the populations after the sweep, which would leave the formed
        // ρ/u* of its cells stale: with one, the next step computes them all.
        if rayon::current_num_threads() == 1 && slab.sponge.is_none() {
            if let Some(n) = slab.force_near.as_ref() {
                self.formed_spans.clone_from(n);
            }
            self.formed_rows.clear();
            self.formed_rows.resize(ny, false);
            let (first, out) = windows();
            let mut next = NextMoments {
                out,
                first_row: first,
                done: &mut self.formed_rows,
            };
            slab.sweep_rows_with_moments(&self.forced, &mut next);
            self.formed_valid = true;
        } else {
            slab.sweep_rows(&self.forced);
        }
        self.idle_s += t.elapsed().as_secs_f64();
    }

    /// Run the loads' exchange (`loads`, given the idle work for its waits) with the
    /// remaining free rows swept while it waits.
    pub fn during_loads<R>(&mut self, slab: &mut FluidSlab, loads: impl FnOnce(Idle) -> R) -> R {
        let (free, done, idle_s) = (&self.free, &mut self.free_done, &mut self.idle_s);
        let mut idle = || sweep_some(slab, free, done, idle_s);
        loads(&mut idle)
    }

    /// Seconds this thread spent sweeping inside the forcing and loads stages this step
    /// (the forced rows included).
    pub fn swept_while_forcing_s(&self) -> f64 {
        self.idle_s
    }

    /// Sweep the free rows not swept yet (every own row is then swept once this step).
    pub fn sweep_rest(&mut self, slab: &mut FluidSlab) {
        slab.sweep_rows(&self.free[self.free_done..]);
    }

    /// After the step: the force buffers come back from the slab (the sweep zeroed the
    /// field where it was non-zero) and the spans to `near` (no allocation per step).
    pub fn take_back(&mut self, slab: &mut FluidSlab, near: &mut RowSpans) {
        if let Some(f) = slab.force_field.take() {
            self.force_buf = f;
        }
        if let Some(s) = slab.force_near.take() {
            *near = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beside_share_scales_by_the_measured_rate_less_ten_percent() {
        // 100 rows in 1 ms beside 2 ms of work: 200 rows fit, 180 asked for.
        assert_eq!(beside_share(100, 1e-3, 2e-3, 1000), 180);
        assert_eq!(beside_share(100, 1e-3, 2e-3, 150), 150);
        // Nothing measured: half.
        assert_eq!(beside_share(0, 0.0, 1e-3, 41), 20);
    }
}
