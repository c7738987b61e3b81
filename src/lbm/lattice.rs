//! The D2Q9 velocity set (lattice units: h = Δt = 1, c_s² = 1/3).
//!
//! Direction numbering (used everywhere in polylbm, also in checkpoints):
//! 0 rest, 1 E, 2 N, 3 W, 4 S, 5 NE, 6 NW, 7 SW, 8 SE.
//! Source: Qian, d'Humières & Lallemand (1992), the standard D2Q9 weights.

/// Number of discrete velocities.
pub const Q: usize = 9;
/// x components of the lattice velocities c_i.
pub const CX: [i32; Q] = [0, 1, 0, -1, 0, 1, -1, -1, 1];
/// y components of the lattice velocities c_i.
pub const CY: [i32; Q] = [0, 0, 1, 0, -1, 1, 1, -1, -1];
/// Lattice weights w_i.
pub const W: [f64; Q] = [
    4.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
];
/// Opposite direction: `c_OPP[i] = −c_i`.
pub const OPP: [usize; Q] = [0, 3, 4, 1, 2, 7, 8, 5, 6];
/// Squared lattice speed of sound c_s² (lattice units).
pub const CS2: f64 = 1.0 / 3.0;

/// Directions that cross a horizontal face going up (c_y = +1): the populations a rank's
/// bottom halo row must receive from the rank below.
pub const UP: [usize; 3] = [2, 5, 6];
/// Directions with c_y = −1: what the top halo row receives from the rank above.
pub const DOWN: [usize; 3] = [4, 7, 8];

/// Second-order equilibrium f_i^eq(ρ, u) = w_i ρ (1 + 3 c·u + 4.5 (c·u)² − 1.5 u²)
/// (paper Eq. 11 in lattice units).
#[inline(always)]
pub fn equilibrium(i: usize, rho: f64, ux: f64, uy: f64) -> f64 {
    let cu = CX[i] as f64 * ux + CY[i] as f64 * uy;
    W[i] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * (ux * ux + uy * uy))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_and_moments_are_isotropic() {
        let s: f64 = W.iter().sum();
        assert!((s - 1.0).abs() < 1e-15);
        for a in 0..2 {
            for b in 0..2 {
                let m: f64 = (0..Q)
                    .map(|i| {
                        let c = [CX[i] as f64, CY[i] as f64];
                        W[i] * c[a] * c[b]
                    })
                    .sum();
                let expect = if a == b { CS2 } else { 0.0 };
                assert!((m - expect).abs() < 1e-15);
            }
        }
        for i in 0..Q {
            assert_eq!(CX[OPP[i]], -CX[i]);
            assert_eq!(CY[OPP[i]], -CY[i]);
        }
        for &i in &UP {
            assert_eq!(CY[i], 1);
        }
        for &i in &DOWN {
            assert_eq!(CY[i], -1);
        }
    }
}
