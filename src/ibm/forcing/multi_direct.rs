//! Multi-direct forcing (Wang, Fan & Luo 2008; Hayashi et al. 2012) on one rank: the
//! iterations of interpolation, direct forcing and spreading of one time step, with the
//! halo exchange of the velocity correction in between, and the gain limit of crowded
//! markers.

use rayon::prelude::*;

mod implicit;
pub use implicit::MarkerValues;

use super::stencil::StencilPlan;
use super::{direct_forcing, ForcingReport, HomeForce, WindowFields};
use crate::ibm::grid::Slab;
use crate::ibm::kernel::DeltaKernel;
use crate::ibm::markers::MarkerSet;
use crate::ibm::IbmError;

/// Multi-direct forcing on one rank (Wang, Fan & Luo 2008; Hayashi et al. 2012; plain
/// direct forcing, paper Eq. 17, is one iteration). Reusable across time steps.
///
/// # Protocol for the coupling loop, per LBM step (all ranks in lockstep)
/// 1. Compute u* = (Σ f c + F_body/2)/ρ and ρ on the own rows and fill every window row
///    (except rows beyond a wall, never read) with the owning rank's values: a halo of at
///    least `kernel.halo_rows()` = support − 1 rows on each side, exchanged like the
///    streaming halo (from ranks further away when slabs are thinner than that). On one
///    rank use a halo of 0: periodic stencil rows wrap onto own rows. Build the
///    [`MarkerSet`] of every particle (owned and ghost) whose markers' stencils may touch
///    the own rows (bounding box within `radius() + 1` rows of them), sorted by global id.
/// 2. [`begin`](Self::begin) with the slab, kernel, markers and window fields.
/// 3. Loop: `s = `[`measure_slip`](Self::measure_slip)`(fields)`, reduce `s` with **max**
///    over all ranks; stop if `iterations() == n_iter` or `s < tol`; else
///    [`iterate_local`](Self::iterate_local)`(fields)`, then exchange the halo rows of the
///    correction ([`correction_mut`](Self::correction_mut), window rows listed by
///    [`halo_rows`](Self::halo_rows); window rows that are images of own rows are filled
///    by `iterate_local` itself) exactly as for u*: each rank sends its own rows of Δu and
///    receives its halo rows. [`run`](Self::run) does this loop with two closures. The
///    own rows of Δu are final after `iterate_local`; only the halo is stale.
/// 4. Hand [`force_field`](Self::force_field) (own rows) to the fluid's Guo forcing.
/// 5. Send [`home_forces`](Self::home_forces) to the particles' owners, which assemble the
///    full marker force list of each particle in marker order and call
///    [`particle_loads`](crate::ibm::particle_loads), plus
///    [`internal_fluid_load`](crate::ibm::internal_fluid_load).
#[derive(Clone, Debug, Default)]
pub struct MultiDirectForcing {
    plan: StencilPlan,
    rho_b: Vec<f64>,
    desired: Vec<[f64; 2]>,
    slip: Vec<[f64; 2]>,
    step_force: Vec<[f64; 2]>,
    force: Vec<[f64; 2]>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    dux: Vec<f64>,
    duy: Vec<f64>,
    /// (window row, own row) pairs of window rows that are images of own rows.
    images: Vec<(usize, usize)>,
    /// (particle id, index within the particle) of each active marker.
    ids: Vec<(u64, u32)>,
    /// The slab of the last step (the arrays keep their shape while it does not change).
    last_slab: Option<Slab>,
    iterations: usize,
    measured: bool,
    begun: bool,
    /// Whether [`run`](Self::run) limits the forcing gain of crowded markers.
    limit_gain: bool,
    /// Whether Δu may be non-zero somewhere (else `begin` need not clear it).
    correction_dirty: bool,
    /// Whether the force field came back all zero
    /// ([`restore_zeroed_force_field`](Self::restore_zeroed_force_field)).
    force_zeroed: bool,
    /// Per active marker: 1 / max(1, g_b), g_b = Σ_b' s_b' h Σ_x D(x − X_b) D(x − X_b')
    /// (1 for every marker unless the gain limit is on).
    gain: Vec<f64>,
    /// Whether `rho_b` holds this step's marker densities (they are gathered with the
    /// first velocity interpolation, in one pass over the stencils).
    densities_ready: bool,
    /// Whether Δu holds the spread arc lengths of the gain limit (s_b' h D), not yet
    /// gathered into `gain` (that happens with the first velocity interpolation).
    arcs_spread: bool,
    /// Scratch of the fused first gather: Σρ D, Σu*_x D, Σu*_y D, Σa D per active marker.
    first: Vec<[f64; 4]>,
}

impl MultiDirectForcing {
    /// An empty forcing state; call [`begin`](Self::begin) each step.
    pub fn new() -> Self {
        Self::default()
    }

    /// Switch the gain limit of [`run`](Self::run) on or off (off by default).
    ///
    /// One direct-forcing iteration changes the interpolated velocity at marker b by
    /// Σ_b' M_bb' (U_b' − U(X_b')), with M_bb' = s_b' h Σ_x D(x − X_b) D(x − X_b') (Guo's
    /// half force f/(2ρ) of F_b' = 2ρ(U_b' − U(X_b'))). A lone marker of a particle
    /// whose markers are one stencil apart has g_b = Σ_b' M_bb' ≈ 1 (Roma3 at 4 h:
    /// 0.99), as intended. Where the stencils of two particles overlap (touching or
    /// nearly touching particles) g_b reaches 2 and more: the same fluid is corrected by
    /// both particles, the velocity overshoots the wanted one by (g_b − 1) × the slip,
    /// and as the slip of the next step is built from that overshoot the gap mode grows
    /// by a factor ≈ g_b − 1 per step (plus the particles' explicit reaction).
    ///
    /// With the limit on, each marker force is multiplied by 1 / max(1, g_b) (a Jacobi
    /// scaling by the row sums of M where they exceed 1): M then has all eigenvalues in
    /// [0, 1] (M R⁻¹ is similar to the non-negative R⁻¹ M with row sums ≤ 1 for
    /// non-negative kernels), so a forcing iteration never overshoots; markers with
    /// g_b ≤ 1 — every marker of a particle away from other particles, for the kernels and
    /// spacings of the shipped cases — keep their force bit for bit. Costs one spreading,
    /// one interpolation and one halo exchange of the correction per step.
    pub fn set_gain_limit(&mut self, on: bool) {
        self.limit_gain = on;
    }

    /// Per active marker, the factor 1 / max(1, g_b) of the last [`run`](Self::run)
    /// (1 everywhere when the gain limit is off); see [`set_gain_limit`](Self::set_gain_limit).
    pub fn gain_factors(&self) -> &[f64] {
        &self.gain
    }

    /// First half of [`gain_factors`](Self::gain_factors): spread s_b' h D into the own
    /// rows of the correction's x component (zero on entry) and exchange the halo. The
    /// next [`take_slips`](Self::take_slips) gathers the sums at every marker with the
    /// densities and velocities, in the same pass, then clears the cells written.
    fn spread_arcs<E: From<IbmError>>(
        &mut self,
        exchange: &mut impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        let slab = self.require_begun()?;
        let nx = slab.grid.nx;
        let own_w = slab.own_in_window();
        let (w0, w1) = (own_w.start * nx, own_w.end * nx);
        // Only the cells the plan spreads to become non-zero: cleared afterwards, not
        // whole slabs (which cost as much as a fluid sweep).
        self.plan.spread_arc(&mut self.dux[w0..w1]);
        for &(k, o) in &self.images {
            let (src, dst) = (w0 + o * nx, k * nx);
            self.dux.copy_within(src..src + nx, dst);
        }
        exchange(&mut self.dux, &mut self.duy)?;
        // duy is zero everywhere here (nothing was spread into it).
        self.arcs_spread = true;
        Ok(())
    }

    /// Zero the arc lengths [`spread_arcs`](Self::spread_arcs) left in Δu: the cells the
    /// plan spread to and the window rows outside the own rows.
    fn clear_arcs(&mut self) -> Result<(), IbmError> {
        let slab = self.require_begun()?;
        let nx = slab.grid.nx;
        let own_w = slab.own_in_window();
        let (w0, w1) = (own_w.start * nx, own_w.end * nx);
        {
            let (plan, dux) = (&self.plan, &mut self.dux[w0..w1]);
            plan.for_entry_cells(|c| dux[c] = 0.0);
        }
        for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
            self.dux[k * nx..(k + 1) * nx].fill(0.0);
        }
        self.arcs_spread = false;
        Ok(())
    }

    /// Start the IBM step: resolve the stencils, interpolate ρ_b, zero the force field and
    /// the correction. Errors if the window is too small or a field has the wrong length.
    pub fn begin(
        &mut self,
        slab: Slab,
        kernel: DeltaKernel,
        markers: &MarkerSet,
        fields: WindowFields<'_>,
    ) -> Result<(), IbmError> {
        let nx = slab.grid.nx;
        let nw = slab.window.ny * nx;
        let own_w = slab.own_in_window();
        if self.begun && self.last_slab == Some(slab) {
            // Same shape as the last (successful) step: only the cells its plan spread to
            // are non-zero in the own rows; the other window rows (halo and images) are few.
            let w0 = own_w.start * nx;
            let dirty = self.correction_dirty;
            let (fx, fy, dux, duy) = (&mut self.fx, &mut self.fy, &mut self.dux, &mut self.duy);
            match (self.force_zeroed, dirty) {
                (true, false) => {
                    debug_assert!(
                        {
                            let mut zero = true;
                            self.plan
                                .for_entry_cells(|c| zero &= fx[c] == 0.0 && fy[c] == 0.0);
                            zero
                        },
                        "restore_zeroed_force_field: the field was not zero"
                    );
                }
                (true, true) => self.plan.for_entry_cells(|c| {
                    dux[w0 + c] = 0.0;
                    duy[w0 + c] = 0.0;
                }),
                (false, _) => self.plan.for_entry_cells(|c| {
                    fx[c] = 0.0;
                    fy[c] = 0.0;
                    if dirty {
                        dux[w0 + c] = 0.0;
                        duy[w0 + c] = 0.0;
                    }
                }),
            }
            if dirty {
                for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
                    self.dux[k * nx..(k + 1) * nx].fill(0.0);
                    self.duy[k * nx..(k + 1) * nx].fill(0.0);
                }
            }
        } else {
            for (v, n) in [
                (&mut self.fx, slab.own.ny * nx),
                (&mut self.fy, slab.own.ny * nx),
                (&mut self.dux, nw),
                (&mut self.duy, nw),
            ] {
                v.clear();
                v.resize(n, 0.0);
            }
        }
        // The arrays are now zero with the slab's shape, whatever fails below.
        self.correction_dirty = false;
        self.force_zeroed = false;
        self.begun = false;
        self.last_slab = Some(slab);
        self.plan.rebuild(slab, kernel, markers)?;
        fields.check(nw)?;
        let n = self.plan.len();
        self.rho_b.clear();
        self.rho_b.resize(n, 1.0);
        self.densities_ready = false;
        self.arcs_spread = false;
        self.desired.clear();
        self.desired
            .extend((0..n).map(|k| markers.velocities()[self.plan.marker(k)]));
        self.ids.clear();
        self.ids.extend((0..n).map(|k| {
            let b = self.plan.marker(k);
            let p = &markers.particles()[markers.particle_of()[b] as usize];
            (p.id, (b - p.markers.start) as u32)
        }));
        for v in [&mut self.slip, &mut self.step_force, &mut self.force] {
            v.clear();
            v.resize(n, [0.0; 2]);
        }
        self.gain.clear();
        self.gain.resize(n, 1.0);
        self.images.clear();
        for k in (0..slab.window.ny).filter(|k| !own_w.contains(k)) {
            if let Some(o) = slab.global_row_of_window(k).and_then(|g| slab.own_row(g)) {
                self.images.push((k, o));
            }
        }
        self.iterations = 0;
        self.measured = false;
        self.begun = true;
        Ok(())
    }

    fn require_begun(&self) -> Result<Slab, IbmError> {
        match (self.begun, self.plan.slab()) {
            (true, Some(s)) => Ok(s),
            _ => Err(IbmError::Protocol("begin() must succeed first")),
        }
    }

    /// Interpolate the corrected velocity u* + Δu at the active markers (Δu must be
    /// complete on the window: after [`iterate_local`](Self::iterate_local) the caller must
    /// have exchanged its halo rows) and store the slips U_b − U(X_b). Returns this rank's
    /// max |U_b − U(X_b)| over markers with fluid support (0 if none); the caller reduces
    /// it with max over ranks (order-independent, hence deterministic).
    pub fn measure_slip(&mut self, fields: WindowFields<'_>) -> Result<f64, IbmError> {
        self.take_slips(fields, true)
    }

    /// [`measure_slip`](Self::measure_slip); the max only if `want_max` (else 0).
    fn take_slips(&mut self, fields: WindowFields<'_>, want_max: bool) -> Result<f64, IbmError> {
        self.require_begun()?;
        if (!self.densities_ready || self.arcs_spread) && !self.correction_dirty {
            // The first interpolation of the step: ρ_b, U(X_b) from u* and (with the gain
            // limit) the gain's sums, in one pass; the same bits as three.
            let n = self.plan.len();
            self.first.clear();
            self.first.resize(n, [0.0; 4]);
            let arcs = self.arcs_spread.then_some(&self.dux[..]);
            self.plan
                .gather_first((fields.rho, fields.ux, fields.uy), arcs, &mut self.first)?;
            for (k, g) in self.first.iter().enumerate() {
                let sw = self.plan.support_weight(k);
                self.rho_b[k] = if sw > 0.0 { g[0] / sw } else { 1.0 };
                self.slip[k] = [g[1], g[2]];
            }
            if self.arcs_spread {
                for (f, g) in self.gain.iter_mut().zip(&self.first) {
                    *f = if g[3] > 1.0 { 1.0 / g[3] } else { 1.0 };
                }
                self.clear_arcs()?;
            }
            self.densities_ready = true;
        } else if self.correction_dirty {
            // Δu is formed only by an iteration, which follows a take_slips: the densities
            // are this step's.
            debug_assert!(self.densities_ready, "correction before the first gather");
            self.plan.interpolate_sum(
                fields.ux,
                fields.uy,
                &self.dux,
                &self.duy,
                &mut self.slip,
            )?;
        } else {
            // Δu = 0 everywhere: u* + Δu is u* (the same bits, but for the sign of a zero
            // sum, which no force or output can see: F = 2ρ(U_b − U) is added to +0).
            self.plan
                .interpolate(fields.ux, fields.uy, &mut self.slip)?;
        }
        let mut max: f64 = 0.0;
        for (k, (s, d)) in self.slip.iter_mut().zip(&self.desired).enumerate() {
            *s = [d[0] - s[0], d[1] - s[1]];
            if self.plan.support_weight(k) > 0.0 {
                if want_max {
                    max = max.max(s[0].hypot(s[1]));
                }
            } else {
                *s = [0.0; 2];
            }
        }
        self.measured = true;
        Ok(max)
    }

    /// One forcing iteration on this rank from the slips of the last
    /// [`measure_slip`](Self::measure_slip): F_b^k = 2ρ_b (U_b − U(X_b)) (paper Eq. 17),
    /// accumulated into the marker forces, spread into the own rows of the force field
    /// (paper Eqs. 15–16), and Δu = f/(2ρ) recomputed on the own rows and their images in
    /// the window. Afterwards the other halo rows of Δu are stale until the caller
    /// exchanges them.
    pub fn iterate_local(&mut self, fields: WindowFields<'_>) -> Result<(), IbmError> {
        self.iterate(fields, true)
    }

    /// [`iterate_local`](Self::iterate_local), forming Δu only if `correct` (nothing reads
    /// it after the last iteration of [`run_fixed`](Self::run_fixed)).
    fn iterate(&mut self, fields: WindowFields<'_>, correct: bool) -> Result<(), IbmError> {
        let slab = self.require_begun()?;
        if !self.measured {
            return Err(IbmError::Protocol(
                "measure_slip() must precede each iterate_local()",
            ));
        }
        let nx = slab.grid.nx;
        fields.check(slab.window.ny * nx)?;
        for ((((f, s), r), t), g) in self
            .step_force
            .iter_mut()
            .zip(&self.slip)
            .zip(&self.rho_b)
            .zip(self.force.iter_mut())
            .zip(&self.gain)
        {
            // The stored slip is U_b − U(X_b): Eq. 17 with the difference already taken.
            *f = direct_forcing(*r, *s, [0.0; 2]);
            if *g != 1.0 {
                *f = [f[0] * g, f[1] * g];
            }
            t[0] += f[0];
            t[1] += f[1];
        }
        self.plan
            .spread(&self.step_force, &mut self.fx, &mut self.fy)?;
        self.iterations += 1;
        self.measured = false;
        if !correct {
            return Ok(());
        }
        self.correction_dirty = true;
        self.correction_from_force(fields, slab.own_in_window().start * nx, nx);
        Ok(())
    }

    /// The velocity correction Δu = f/(2ρ) (Guo's half force) of the force field now in
    /// `fx`, `fy`, at the cells the plan spreads to on the own rows (window offset `w0`,
    /// row length `nx`), then copied to the rows that are images of own rows; the halo
    /// rows are left to the caller's exchange. Each cell on its own: the same bits on the
    /// parallel and the serial path.
    fn correction_from_force(&mut self, fields: WindowFields<'_>, w0: usize, nx: usize) {
        // f, hence Δu, is zero outside the cells spreading writes (zeroed at begin).
        let (fx, fy) = (&self.fx, &self.fy);
        let rho = &fields.rho[w0..w0 + fx.len()];
        let w1 = w0 + fx.len();
        let (dux, duy) = (&mut self.dux[w0..w1], &mut self.duy[w0..w1]);
        if self.plan.parallel() {
            let plan = &self.plan;
            dux.par_chunks_mut(nx)
                .zip(duy.par_chunks_mut(nx))
                .enumerate()
                .for_each(|(r, (du, dv))| {
                    let o = r * nx;
                    plan.for_row_cells(r, |c| {
                        du[c] = fx[o + c] / (2.0 * rho[o + c]);
                        dv[c] = fy[o + c] / (2.0 * rho[o + c]);
                    })
                });
        } else {
            self.plan.for_entry_cells(|c| {
                dux[c] = fx[c] / (2.0 * rho[c]);
                duy[c] = fy[c] / (2.0 * rho[c]);
            });
        }
        for &(k, o) in &self.images {
            let (src, dst) = (w0 + o * nx, k * nx);
            self.dux.copy_within(src..src + nx, dst);
            self.duy.copy_within(src..src + nx, dst);
        }
    }

    /// [`MultiDirectForcing::run`] with a fixed number of iterations: the slip is measured
    /// locally before each iteration but not reduced over the ranks, and not measured after
    /// the last one (one interpolation pass and I + 1 reductions fewer per step); the
    /// forces are the same bits as `run` with `tol = 0`. The correction Δu of the last
    /// iteration is not formed (nor exchanged): [`correction`](Self::correction) then
    /// holds that of the iteration before.
    pub fn run_fixed<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        n_iter: usize,
        mut exchange: impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        if self.limit_gain && self.iterations == 0 {
            self.spread_arcs(&mut exchange)?;
        }
        while self.iterations < n_iter {
            self.take_slips(fields, false)?;
            // Δu after the last iteration would be read by nobody: not formed, not sent.
            let last = self.iterations + 1 == n_iter;
            self.iterate(fields, !last)?;
            if !last {
                exchange(&mut self.dux, &mut self.duy)?;
            }
        }
        Ok(())
    }

    /// Run the whole multi-direct forcing loop of the protocol (step 3). `exchange` must
    /// fill the halo rows of the correction (window arrays Δu_x, Δu_y, row-major
    /// `window.ny × nx`; rows to fill: [`halo_rows`](Self::halo_rows)) from the owning
    /// ranks; `max_over_ranks` returns the max of its argument over all ranks. On one rank
    /// pass `|_, _| Ok(())` and `|s| s`.
    pub fn run<E: From<IbmError>>(
        &mut self,
        fields: WindowFields<'_>,
        n_iter: usize,
        tol: f64,
        mut exchange: impl FnMut(&mut [f64], &mut [f64]) -> Result<(), E>,
        mut max_over_ranks: impl FnMut(f64) -> f64,
    ) -> Result<ForcingReport, E> {
        let mut report = ForcingReport::default();
        if self.limit_gain && self.iterations == 0 {
            self.spread_arcs(&mut exchange)?;
        }
        loop {
            let s = max_over_ranks(self.measure_slip(fields)?);
            report.slip.push(s);
            if self.iterations >= n_iter || s < tol {
                break;
            }
            self.iterate_local(fields)?;
            exchange(&mut self.dux, &mut self.duy)?;
        }
        report.iterations = self.iterations;
        Ok(report)
    }

    /// Forcing iterations done since [`begin`](Self::begin).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The force density on the own rows (row-major `own.ny × nx`, lattice units), to be
    /// added to the fluid's Guo forcing.
    pub fn force_field(&self) -> (&[f64], &[f64]) {
        (&self.fx, &self.fy)
    }

    /// Take the force field buffers (as [`force_field`](Self::force_field)) without a copy,
    /// e.g. to hand them to the fluid sweep; give them back unchanged with
    /// [`restore_force_field`](Self::restore_force_field) before the next
    /// [`begin`](Self::begin), which then clears only the cells the last plan spread to.
    pub fn take_force_field(&mut self) -> (Vec<f64>, Vec<f64>) {
        (std::mem::take(&mut self.fx), std::mem::take(&mut self.fy))
    }

    /// Return the buffers of [`take_force_field`](Self::take_force_field). Anything else
    /// (e.g. empty vectors) makes the next [`begin`](Self::begin) start from fresh zeros.
    pub fn restore_force_field(&mut self, (fx, fy): (Vec<f64>, Vec<f64>)) {
        let n = self.last_slab.map(|s| s.own.ny * s.grid.nx);
        if Some(fx.len()) != n || Some(fy.len()) != n {
            self.last_slab = None;
        }
        self.fx = fx;
        self.fy = fy;
        self.force_zeroed = false;
    }

    /// [`restore_force_field`](Self::restore_force_field) of buffers that the caller
    /// zeroed everywhere (e.g. the fluid sweep, which clears the field where it used it:
    /// [`crate::lbm::stream_collide_rows_clearing`]), so the next [`begin`](Self::begin)
    /// need not clear them. Checked at the last plan's cells in debug builds.
    pub fn restore_zeroed_force_field(&mut self, field: (Vec<f64>, Vec<f64>)) {
        self.restore_force_field(field);
        self.force_zeroed = true;
    }

    /// The velocity correction Δu on the window (row-major `window.ny × nx`).
    pub fn correction(&self) -> (&[f64], &[f64]) {
        (&self.dux, &self.duy)
    }

    /// Mutable correction on the window, for the caller's halo exchange: write the rows
    /// listed by [`halo_rows`](Self::halo_rows) with the owning ranks' values; do not
    /// change the own rows.
    pub fn correction_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.dux, &mut self.duy)
    }

    /// The window rows the caller must fill after each [`iterate_local`](Self::iterate_local),
    /// as (window row, global row): every window row that is neither an own row, nor an
    /// image of one, nor beyond a wall.
    pub fn halo_rows(&self) -> Vec<(usize, usize)> {
        let Some(slab) = self.plan.slab() else {
            return Vec::new();
        };
        let own_w = slab.own_in_window();
        (0..slab.window.ny)
            .filter(|k| !own_w.contains(k))
            .filter_map(|k| slab.global_row_of_window(k).map(|g| (k, g)))
            .filter(|&(_, g)| slab.own_row(g).is_none())
            .collect()
    }

    /// The stencil plan of this step.
    pub fn plan(&self) -> &StencilPlan {
        &self.plan
    }

    /// Total force density F_b (sum over the iterations) of each active marker, as
    /// (marker index in the set, F_b), in marker order.
    pub fn marker_forces(&self) -> impl Iterator<Item = (usize, [f64; 2])> + '_ {
        self.force
            .iter()
            .enumerate()
            .map(|(k, f)| (self.plan.marker(k), *f))
    }

    /// Marker densities ρ_b of the active markers (gathered by the first
    /// [`measure_slip`](Self::measure_slip) or forcing iteration of the step; 1 before).
    pub fn marker_densities(&self) -> &[f64] {
        &self.rho_b
    }

    /// Slips U_b − U(X_b) of the active markers at the last [`measure_slip`](Self::measure_slip).
    pub fn slips(&self) -> &[[f64; 2]] {
        &self.slip
    }

    /// The forces of the markers whose home row this rank owns (each marker is home on
    /// exactly one rank), in marker order; the particle owners need them for
    /// [`particle_loads`](crate::ibm::particle_loads).
    pub fn home_forces(&self) -> impl Iterator<Item = HomeForce> + '_ {
        (0..self.plan.len())
            .filter(|&k| self.plan.is_home(k))
            .map(|k| HomeForce {
                particle: self.ids[k].0,
                index: self.ids[k].1,
                force: self.force[k],
            })
    }

    /// Write the total force of every active marker into `out[marker index]` (length =
    /// markers in the set). On a single rank every marker in the lattice is active, so this
    /// is the complete input of [`particle_loads`](crate::ibm::particle_loads).
    pub fn marker_forces_into(&self, out: &mut [[f64; 2]]) -> Result<(), IbmError> {
        if out.len() != self.plan.n_markers {
            return Err(IbmError::Length {
                what: "marker force output",
                got: out.len(),
                expected: self.plan.n_markers,
            });
        }
        for (b, f) in self.marker_forces() {
            out[b] = f;
        }
        Ok(())
    }
}
