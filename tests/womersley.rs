//! Time-dependent driving is exact: Womersley flow in a plane channel, periodic in x, with
//! half-way bounce-back walls at y = 0 and y = H, driven by the oscillating body force
//! g(t) = G cos(ωt) (`fluid.body_force_waveform`, a sine of phase π/2).
//!
//! Analytic solution (Womersley 1955, J. Physiol. 127, 553–563, for a pipe; the plane
//! channel is the same derivation with cosh in place of J₀, e.g. Landau & Lifshitz, *Fluid
//! Mechanics*, §24, problem 5): with u(y, t) = Re{U(y) e^{iωt}}, ∂u/∂t = g + ν ∂²u/∂y²
//! gives iω U = G + ν U'', U(±H/2) = 0, so
//!
//!   U(y') = (G/(iω)) [1 − cosh(λ y')/cosh(λ H/2)],   λ = √(iω/ν),
//!
//! y' = y − H/2 from the centre line; the Womersley number is α = (H/2)√(ω/ν).
//!
//! Lattice (h = Δt = 1 in SI too: h = 1 m, ν = 1/6 m²/s, τ = 1): H = ny cells, the walls
//! half-way, so cell j's centre is at y = j + ½. The fields after step n are at t = n Δt
//! and their velocity carries the Guo half-force shift u = (Σ f c + F(t)/2)/ρ with the same
//! g(t) (`lbm::driving::Driving`). The run lasts at least 8 viscous times H²/(π²ν) so the
//! start transient (slowest mode e^{−νπ²t/H²}) has decayed below e^{−8} ≈ 3·10⁻⁴ of the
//! peak; the last period is compared at 8 phases. Tolerance (issue #22): 1 % of the peak
//! velocity, at every cell and phase.

mod common;
use common::*;
use num_complex::Complex64;

const NY: usize = 64;
const NU: f64 = 1.0 / 6.0;

/// U(y') of the module doc at the cell centres, j = 0..NY.
fn womersley(g: f64, omega: f64, t: f64) -> Vec<f64> {
    let h = NY as f64;
    let lambda = (Complex64::i() * omega / NU).sqrt();
    let a = Complex64::new(g, 0.0) / (Complex64::i() * omega);
    let e = Complex64::from_polar(1.0, omega * t);
    (0..NY)
        .map(|j| {
            let y = j as f64 + 0.5 - h / 2.0;
            let u = a * (1.0 - (lambda * y).cosh() / (lambda * h / 2.0).cosh());
            (u * e).re
        })
        .collect()
}

/// Run the channel with period `period` steps (a multiple of 8) and amplitude `g`; return
/// the largest error over the last period's 8 phases and cells, relative to the peak of
/// the analytic velocity over that period, the same error against the solution one step
/// later (a waveform read one time level off), and α.
fn run_womersley(tag: &str, period: u64, g: f64) -> (f64, f64, f64) {
    let omega = std::f64::consts::TAU / period as f64;
    let alpha = NY as f64 / 2.0 * (omega / NU).sqrt();
    let viscous = (NY * NY) as f64 / (std::f64::consts::PI.powi(2) * NU);
    let periods = ((8.0 * viscous) / period as f64).ceil() as u64 + 1;
    let steps = periods * period;
    let text = format!(
        r#"
name = "womersley"
[domain]
lx = 4.0
ly = {NY}.0
h = 1.0
[fluid]
rho = 1.0
nu = {NU:e}
tau = 1.0
collision = "trt"
body_force = [{g:e}, 0.0]
body_force_waveform = {{ kind = "sine", period = {period}.0, phase = {phase:e}, amplitude = 1.0 }}
[boundary]
left = {{ type = "periodic" }}
right = {{ type = "periodic" }}
bottom = {{ type = "wall" }}
top = {{ type = "wall" }}
[time]
end = {steps}.0
[output]
interval = {every}.0
progress = "off"
particle_series = "csv"
[checkpoint]
at_end = false
"#,
        phase = std::f64::consts::FRAC_PI_2,
        every = period / 8,
    );
    let (o, dir) = run_case_text(tag, &text, &[], 1);
    assert_ok(&o);
    let (mut worst, mut worst_late, mut peak) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..8 {
        let step = steps - period + k * period / 8;
        let s = read_fields(&dir, step);
        let exact = womersley(g, omega, step as f64);
        let late = womersley(g, omega, step as f64 + 1.0);
        peak = exact.iter().fold(peak, |m, v| m.max(v.abs()));
        for (j, (e, l)) in exact.iter().zip(&late).enumerate() {
            // Rows are identical in x up to round-off: take column 0.
            let u = s.u[(j * s.nx) * 2];
            worst = worst.max((u - e).abs());
            worst_late = worst_late.max((u - l).abs());
            assert!(s.u[(j * s.nx) * 2 + 1].abs() < 1e-12, "u_y ≠ 0 at row {j}");
        }
    }
    (worst / peak, worst_late / peak, alpha)
}

#[test]
fn womersley_alpha_2_profile_within_1_percent_of_peak() {
    // T = 9600 steps: α = 32 √(2π/(9600 ν)) = 2.005. G: peak ≈ 0.025 (Mach 0.04).
    let (e, late, alpha) = run_womersley("womersley-a2", 9600, 1e-5);
    eprintln!(
        "Womersley α = {alpha:.3}: max error {:.4} % of the peak ({:.4} % against t + Δt)",
        100.0 * e,
        100.0 * late
    );
    assert!((alpha - 2.0).abs() < 0.01);
    assert!(
        e < 0.01,
        "α = {alpha:.3}: error {:.3} % of the peak",
        100.0 * e
    );
}

#[test]
fn womersley_alpha_10_profile_within_1_percent_of_peak() {
    // T = 384 steps: α = 32 √(2π/(384 ν)) = 10.03; the Stokes layer √(2ν/ω) is 4.5 cells.
    let (e, late, alpha) = run_womersley("womersley-a10", 384, 3e-4);
    eprintln!(
        "Womersley α = {alpha:.3}: max error {:.4} % of the peak ({:.4} % against t + Δt)",
        100.0 * e,
        100.0 * late
    );
    assert!((alpha - 10.0).abs() < 0.05);
    // At ωΔt = 0.016 the comparison resolves one time step: the solution one step later
    // is off by far more, so a force read a time level late would show.
    assert!(late > 5.0 * e, "one step off: {late:e} vs {e:e}");
    assert!(
        e < 0.01,
        "α = {alpha:.3}: error {:.3} % of the peak",
        100.0 * e
    );
}
