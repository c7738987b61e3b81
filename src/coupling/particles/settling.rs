//! Estimated settling speed of a case's particles, for `polylbm check`: the terminal
//! velocity of each particle falling alone in unbounded fluid, from its buoyant weight and
//! the drag law of a circular cylinder of the same area (2D: forces per unit depth).
//!
//! Balance per unit depth: |ρ_p − ρ_f| A g = ½ ρ_f U² d C_D(Re), Re = U d/ν, with
//! d = 2 √(A/π) the diameter of the disk of equal area. This is an estimate of the speed a
//! particle reaches, not of the fluid: wakes move faster (≈ 1.8× in the 18-polygon case's
//! notes), a dense cloud falls faster as a whole, and walls and hindered settling slow it.

use crate::config::{Case, Derived};
use crate::dem::DemWorld;

/// Drag coefficient of a circular cylinder in steady cross-flow, C_D = F/(½ ρ U² d) per unit
/// length, as a function of Re = U d/ν.
///
/// - Re < 1: Lamb's (1911) Oseen solution, C_D = 8π / (Re (2.002 − ln Re)) (Lamb, *Phil. Mag.*
///   21, 112–121; see White, *Viscous Fluid Flow*, 3rd ed. 2006, §3-9).
/// - Re ≥ 1: White's curve fit to the measured drag, C_D ≈ 1 + 10 Re^(−2/3), stated for
///   1 ≤ Re ≤ 2·10⁵ (White 2006, §3-9, within about 10 % of the data).
pub fn cylinder_drag_coefficient(re: f64) -> f64 {
    if re < 1.0 {
        8.0 * std::f64::consts::PI / (re * (2.002 - re.ln()))
    } else {
        1.0 + 10.0 * re.powf(-2.0 / 3.0)
    }
}

/// Terminal speed (m/s) of a 2D body of area `area` (m²) and equal-area diameter
/// d = 2√(A/π), whose buoyant weight per unit depth is `weight` (N/m), in a fluid of density
/// `rho_f` (kg/m³) and kinematic viscosity `nu` (m²/s): the root U of
/// ½ ρ_f U² d C_D(U d/ν) = weight, found by bisection (the drag grows with U on each branch
/// of [`cylinder_drag_coefficient`]; at the branches' join, Re = 1, the bisection ends on the
/// join). Returns (U, Re).
pub fn terminal_velocity(weight: f64, area: f64, rho_f: f64, nu: f64) -> (f64, f64) {
    let d = 2.0 * (area / std::f64::consts::PI).sqrt();
    if weight <= 0.0 || d <= 0.0 || rho_f <= 0.0 || nu <= 0.0 {
        return (0.0, 0.0);
    }
    let drag = |u: f64| {
        let re = u * d / nu;
        0.5 * rho_f * u * u * d * cylinder_drag_coefficient(re)
    };
    // Bracket: grow the upper bound until the drag exceeds the weight.
    let mut hi = nu / d; // Re = 1
    while drag(hi) < weight {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if drag(mid) < weight {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let u = 0.5 * (lo + hi);
    (u, u * d / nu)
}

/// The fastest estimated settling of a case's mobile particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settling {
    /// Settling speed (m/s) of the fastest particle alone: its terminal speed, or the
    /// free-fall bound if the run is too short to reach it.
    pub speed: f64,
    /// Its particle Reynolds number U d/ν (d: equal-area diameter).
    pub reynolds: f64,
    /// Its id.
    pub id: u64,
}

/// The largest settling speed over the mobile particles of `world` in a fluid of density
/// `rho_f` and viscosity `nu` within `t_end` seconds from rest: the terminal speed, or, if
/// smaller, the free-fall bound a·t_end with a = buoyant weight / mass (no drag, no added
/// mass: an upper bound), for runs too short to reach it. `None` when no particle has a
/// buoyant weight (no gravity, neutral buoyancy, or all fixed).
pub fn settling_estimate(world: &DemWorld, rho_f: f64, nu: f64, t_end: f64) -> Option<Settling> {
    let mut best: Option<Settling> = None;
    for p in world.store().as_slice() {
        if p.fixed {
            continue;
        }
        let w = world.gravity_force(p).norm();
        let (terminal, _) = terminal_velocity(w, p.area(), rho_f, nu);
        let speed = terminal.min(w / p.mass * t_end);
        let reynolds = speed * 2.0 * (p.area() / std::f64::consts::PI).sqrt() / nu;
        if speed > 0.0 && best.map_or(true, |b| speed > b.speed) {
            best = Some(Settling {
                speed,
                reynolds,
                id: p.id,
            });
        }
    }
    best
}

/// The largest speed (m/s) a case is expected to reach, and where it comes from: the largest
/// of what the case sets or its body force implies ([`Derived::u_max`]), the particles'
/// initial speeds and their settling estimate ([`settling_estimate`]). `polylbm check`
/// computes its Mach and Reynolds numbers from it, and the PNG snapshots their fixed colour
/// scale.
pub fn speed_estimate(case: &Case, d: &Derived, world: Option<&DemWorld>) -> (f64, &'static str) {
    let mut u = d.u_max;
    if let Some(w) = world {
        if let Some(s) = settling_estimate(w, case.fluid.rho, case.fluid.nu, case.time.end) {
            if s.speed > u.0 {
                u = (s.speed, "particle settling (estimate)");
            }
        }
        for p in w.store().as_slice() {
            if p.vel.norm() > u.0 {
                u = (p.vel.norm(), "particle initial velocity");
            }
        }
    }
    u
}

/// [`speed_estimate`] of the case as written (its own particles, built from the case: not a
/// restarted run's state), for the start-up log's Mach number and the PNG colour scale.
pub fn case_speed_estimate(case: &Case, d: &Derived) -> (f64, &'static str) {
    let world = if case.particles.is_empty() {
        None
    } else {
        super::build_world(case).ok()
    };
    speed_estimate(case, d, world.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The drag balance holds at the root, on both branches of the drag law.
    #[test]
    fn terminal_velocity_balances_weight_and_drag() {
        let (rho_f, nu) = (1000.0, 1e-6);
        for (w, a) in [(1e-9, 1e-10), (1e-4, 3e-6), (0.054, 3.14e-6)] {
            let (u, re) = terminal_velocity(w, a, rho_f, nu);
            let d = 2.0 * (a / std::f64::consts::PI).sqrt();
            assert!((re - u * d / nu).abs() <= 1e-12 * re.max(1.0));
            let drag = 0.5 * rho_f * u * u * d * cylinder_drag_coefficient(re);
            assert!((drag - w).abs() <= 1e-9 * w, "w {w}: drag {drag}, Re {re}");
        }
    }

    /// The 18-polygon case's header (cases/sedimentation_18_polygons.toml) estimates by hand
    /// a 2 mm particle with Δρ/ρ_f = 1.75 in water settling at ≈ 0.2 m/s with C_D ≈ 1.2 at
    /// Re ≈ 400; White's fit gives C_D = 1.18 there, so U = 0.214 m/s, Re = 428.
    #[test]
    fn a_2mm_polygon_of_the_18_polygon_case_settles_at_about_0_2_m_per_s() {
        let d: f64 = 0.002;
        let a = std::f64::consts::PI * d * d / 4.0;
        let w = 1750.0 * 9.81 * a;
        let (u, re) = terminal_velocity(w, a, 1000.0, 1e-6);
        assert!((u - 0.214).abs() < 0.002, "U = {u}");
        assert!((re - 428.0).abs() < 5.0, "Re = {re}");
    }

    /// Lamb's branch: at Re = 0.1, C_D = 8π/(0.1 (2.002 + 2.3026)) = 58.38.
    #[test]
    fn lamb_branch_at_re_0_1() {
        assert!((cylinder_drag_coefficient(0.1) - 58.38).abs() < 0.01);
        assert!((cylinder_drag_coefficient(1000.0) - 1.1).abs() < 1e-12);
    }
}
