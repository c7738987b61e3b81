//! The fluid momentum inside each particle, the sums whose lagged time derivative is the
//! internal-fluid term of the hydrodynamic load (Uhlmann 2005; Kempe & Fröhlich 2012; see
//! `set_loads` in `forcing.rs`).

use rayon::prelude::*;

use super::ParticleCoupling;
use crate::geometry::Vec2;
use crate::parallel::Decomposition;

/// One particle image's block of cells for the inside sums: the rows `j0..j1` (global,
/// own rows of this rank) of the box `i0 .. i0 + ncols`, whose cover fractions start at
/// `phi_at` of the pooled φ buffer (row `j0` first; the block's fractions go on to the
/// box's top row, above the own rows), and whose row sums go to `res_at ..` of the
/// result buffer.
struct Block {
    id: u64,
    dest: usize,
    i0: usize,
    ncols: usize,
    j0: usize,
    j1: usize,
    phi_at: usize,
    res_at: usize,
    /// The particle image's centroid in lattice units.
    xc: Vec2,
    /// The outline in lattice units (cell (i, j) is [i, i+1] × [j, j+1]), CCW.
    outline: Vec<Vec2>,
}

/// Buffers of [`ParticleCoupling::inside_momentum`] kept between steps.
#[derive(Debug, Default)]
pub(super) struct InsideScratch {
    phi: Vec<f64>,
    res: Vec<[f64; 3]>,
    items: Vec<(u32, u32)>,
    /// Scratch of `cell_areas_in` on the calling thread.
    areas: Vec<f64>,
}

/// Below this many cells (or with one thread) the inside sums run on the calling thread.
const PAR_MIN_CELLS: usize = 32_768;

impl ParticleCoupling {
    /// Fluid momentum inside every owned particle, Σ_cells φ_c u_c and
    /// Σ_cells φ_c (x_c − X_p) × u_c (lattice units), with φ_c the exact fraction of cell c
    /// covered by the polygon (so the sum changes smoothly as the particle moves), all
    /// cells of the particle's box from one pass over its edges
    /// ([`crate::geometry::cell_areas`]).
    ///
    /// u_c is the velocity of this step *with* the IBM force, u* + f/(2ρ) (Guo's velocity,
    /// `force` = this step's force field of the own rows), not the pre-forcing u*. With u*
    /// the sum of step n holds the inside part of the force of step n − 1 while the marker
    /// sum holds that of step n: for a force alternating from step to step the internal term
    /// then adds to the marker reaction instead of cancelling part of it, and a period-2
    /// rotation mode grew (DKT disks, trailing particle: ω flipping ±4 rad/s every step at
    /// t ≈ 0.5 s; with u* + f/(2ρ) |ω| stays below 0.01 rad/s there).
    /// Each row's sum is formed by the rank owning the row, left to right; returned per
    /// destination (the particle's owner), which [`ParticleCoupling::set_loads`] sends and
    /// adds in global row order: the result does not depend on the decomposition.
    ///
    /// Three passes: the blocks and their cover fractions (per particle), the row sums
    /// taken in lattice order (row by row, left to right across the particles: the fields
    /// stream through the cache instead of being fetched a short row segment at a time per
    /// particle, which left the sums waiting on memory), and the rows listed per particle
    /// as before. The first two run on the pool's threads for large sets; every row sum is
    /// the same function of the same values whichever pass or thread forms it, so the bits
    /// do not depend on the order or the thread count.
    pub(super) fn inside_momentum(
        &mut self,
        decomp: &Decomposition,
        force: (&[f64], &[f64]),
    ) -> Vec<Vec<f64>> {
        let (h, nx) = (self.h, self.grid.nx);
        let (y0, y1) = (decomp.y0, decomp.y0 + decomp.ny);
        let mut out: Vec<Vec<f64>> = vec![Vec::new(); decomp.size];
        // Pass 1: the blocks (boxes clipped to the own rows) and their cover fractions.
        let mut blocks: Vec<Block> = Vec::new();
        let (mut phi_len, mut res_len) = (0, 0);
        for id in &self.local_ids {
            let p = self.world.particle(*id).expect("id from the store");
            let dest = self.owner_of(*id);
            // Across a periodic side, the image of the particle holds the cells there
            // (each lattice cell lies in one image: particles are shorter than half a period).
            for (shift, b) in self.images(&p.aabb, 0.0) {
                let (lo, hi) = (b.min / h, b.max / h);
                let (i0, i1) = (
                    (lo.x.floor().max(0.0)) as usize,
                    (hi.x.floor() as usize).min(nx - 1),
                );
                // Rows from the own rows' first up to the box's top: the areas of a row
                // do not depend on where the block starts (see `cell_areas`), so every
                // rank gets the same bits for the rows it owns.
                let (j0, jtop) = (
                    (lo.y.floor().max(0.0) as usize).max(y0),
                    hi.y.floor() as usize + 1,
                );
                let j1 = jtop.min(y1);
                if j0 >= j1 || i0 > i1 {
                    continue;
                }
                let mut outline: Vec<Vec2> =
                    p.world_vertices.iter().map(|v| (v + shift) / h).collect();
                if crate::geometry::shoelace_area(&outline) < 0.0 {
                    outline.reverse();
                }
                let ncols = i1 + 1 - i0;
                blocks.push(Block {
                    id: *id,
                    dest,
                    i0,
                    ncols,
                    j0,
                    j1,
                    phi_at: phi_len,
                    res_at: res_len,
                    xc: (p.pos + shift) / h,
                    outline,
                });
                phi_len += ncols * (jtop - j0);
                res_len += j1 - j0;
            }
        }
        let par = rayon::current_num_threads() > 1 && phi_len >= PAR_MIN_CELLS;
        let InsideScratch {
            phi,
            res,
            items,
            areas,
        } = &mut self.inside_scratch;
        // `cell_areas` sets every value of its block.
        phi.resize(phi_len, 0.0);
        {
            // One disjoint piece of `phi` per block, in block order.
            let mut pieces: Vec<(&Block, &mut [f64])> = Vec::with_capacity(blocks.len());
            let mut rest = &mut phi[..];
            for (k, b) in blocks.iter().enumerate() {
                let end = blocks.get(k + 1).map_or(phi_len, |n| n.phi_at);
                let (piece, tail) = rest.split_at_mut(end - b.phi_at);
                pieces.push((b, piece));
                rest = tail;
            }
            let fill = |(b, piece): &mut (&Block, &mut [f64]), buf: &mut Vec<f64>| {
                let nrows = piece.len() / b.ncols;
                crate::geometry::cell_areas_in(
                    &b.outline,
                    b.i0 as f64,
                    b.j0 as f64,
                    b.ncols,
                    nrows,
                    piece,
                    buf,
                );
            };
            if par {
                pieces
                    .par_iter_mut()
                    .for_each_init(Vec::new, |buf, p| fill(p, buf));
            } else {
                pieces.iter_mut().for_each(|p| fill(p, areas));
            }
        }
        // Pass 2: the row sums in lattice order: (row, block) bucketed by row (a counting
        // sort: the rows are the own rows), blocks in order within a row.
        let nrows = y1 - y0;
        let mut start = vec![0u32; nrows + 1];
        for b in &blocks {
            for j in b.j0..b.j1 {
                start[j - y0 + 1] += 1;
            }
        }
        for r in 0..nrows {
            start[r + 1] += start[r];
        }
        items.clear();
        items.resize(res_len, (0, 0));
        for (k, b) in blocks.iter().enumerate() {
            for j in b.j0..b.j1 {
                let at = &mut start[j - y0];
                items[*at as usize] = (j as u32, k as u32);
                *at += 1;
            }
        }
        let (win_rho, win_ux, win_uy, halo) =
            (&self.win_rho, &self.win_ux, &self.win_uy, self.halo);
        // Scratch per thread: the velocities of a row and r_x per column.
        type Scratch = (Vec<[f64; 2]>, Vec<f64>);
        let row_sum = |&(j, k): &(u32, u32), (vel, rxs): &mut Scratch| {
            let (b, j) = (&blocks[k as usize], j as usize);
            let c = (j - y0) * nx + b.i0;
            let (cw, cols) = (c + halo * nx, c..c + b.ncols);
            // r_x per column (the same bits as forming it per cell).
            rxs.clear();
            rxs.extend((b.i0..b.i0 + b.ncols).map(|i| i as f64 + 0.5 - b.xc.x));
            let p0 = b.phi_at + (j - b.j0) * b.ncols;
            let sums = crate::ibm::inside_row_sums(
                &phi[p0..p0 + b.ncols],
                &win_rho[cw..],
                (&win_ux[cw..], &win_uy[cw..]),
                (&force.0[cols.clone()], &force.1[cols]),
                (rxs, j as f64 + 0.5 - b.xc.y),
                vel,
            );
            (b.res_at + (j - b.j0), sums)
        };
        res.clear();
        res.resize(res_len, [0.0; 3]);
        if par {
            let got: Vec<(usize, [f64; 3])> = items
                .par_iter()
                .map_init(Scratch::default, |sc, it| row_sum(it, sc))
                .collect();
            for (slot, s) in got {
                res[slot] = s;
            }
        } else {
            let mut sc = Scratch::default();
            for it in items.iter() {
                let (slot, s) = row_sum(it, &mut sc);
                res[slot] = s;
            }
        }
        // Pass 3: per particle, rows in order, as the owners expect them.
        for b in &blocks {
            for j in b.j0..b.j1 {
                let [mx, my, l] = res[b.res_at + (j - b.j0)];
                out[b.dest].extend_from_slice(&[b.id as f64, j as f64, mx, my, l]);
            }
        }
        out
    }
}
