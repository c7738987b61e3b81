//! Slab decomposition: the ny rows of the lattice are split into contiguous blocks, one per
//! rank: as evenly as possible (the first ny mod size ranks get one row more), or by a
//! per-row cost ([`balanced_starts`]: rows near particles cost more).

use std::sync::Arc;

/// Rows [y0, y0 + ny) of rank `rank` out of `size` for a lattice of `ny_global` rows.
pub fn split_rows(ny_global: usize, size: usize, rank: usize) -> (usize, usize) {
    let base = ny_global / size;
    let extra = ny_global % size;
    let ny = base + usize::from(rank < extra);
    let y0 = rank * base + rank.min(extra);
    (y0, ny)
}

/// This rank's place in the decomposition: contiguous blocks of rows, one per rank in rank
/// order, not necessarily equal (see [`balanced_starts`]); every rank holds the same split.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Decomposition {
    /// This rank.
    pub rank: usize,
    /// Number of ranks.
    pub size: usize,
    /// Global rows.
    pub ny_global: usize,
    /// First global row owned here.
    pub y0: usize,
    /// Rows owned here.
    pub ny: usize,
    /// Whether the y direction is periodic (the last slab's upper neighbour is the first).
    pub periodic_y: bool,
    /// First row of every rank, then `ny_global` (`size + 1` entries, increasing).
    starts: Arc<[usize]>,
}

impl Decomposition {
    /// The even decomposition ([`split_rows`]) of `ny_global` rows over `size` ranks, seen
    /// from `rank`.
    pub fn new(ny_global: usize, size: usize, rank: usize, periodic_y: bool) -> Self {
        let mut starts: Vec<usize> = (0..size)
            .map(|r| split_rows(ny_global, size, r).0)
            .collect();
        starts.push(ny_global);
        Self::with_starts(starts, rank, periodic_y)
    }

    /// The decomposition whose rank r owns rows `starts[r]..starts[r + 1]`, seen from
    /// `rank`. Panics unless the starts begin at 0 and strictly increase (every rank owns
    /// at least one row).
    pub fn with_starts(starts: Vec<usize>, rank: usize, periodic_y: bool) -> Self {
        assert!(
            starts.len() >= 2 && starts[0] == 0,
            "row starts must begin at 0"
        );
        assert!(
            starts.windows(2).all(|w| w[0] < w[1]),
            "every rank needs at least one row: {starts:?}"
        );
        let size = starts.len() - 1;
        assert!(rank < size);
        Self {
            rank,
            size,
            ny_global: starts[size],
            y0: starts[rank],
            ny: starts[rank + 1] - starts[rank],
            periodic_y,
            starts: starts.into(),
        }
    }

    /// The same split seen from another rank.
    pub fn of_rank(&self, rank: usize) -> Self {
        Self::with_starts(self.starts.to_vec(), rank, self.periodic_y)
    }

    /// First row of every rank, then `ny_global`.
    pub fn starts(&self) -> &[usize] {
        &self.starts
    }

    /// Rows [y0, y0 + ny) of rank `r`.
    pub fn rows_of(&self, r: usize) -> (usize, usize) {
        (self.starts[r], self.starts[r + 1] - self.starts[r])
    }

    /// Rank below (smaller y), if any.
    pub fn below(&self) -> Option<usize> {
        if self.rank > 0 {
            Some(self.rank - 1)
        } else if self.periodic_y {
            Some(self.size - 1)
        } else {
            None
        }
    }

    /// Rank above (larger y), if any.
    pub fn above(&self) -> Option<usize> {
        if self.rank + 1 < self.size {
            Some(self.rank + 1)
        } else if self.periodic_y {
            Some(0)
        } else {
            None
        }
    }

    /// Owner rank of global row `y` (0 ≤ y < ny_global).
    pub fn owner_of_row(&self, y: usize) -> usize {
        self.starts[1..self.size].partition_point(|&s| s <= y)
    }
}

/// Row starts (as [`Decomposition::starts`]) that split rows of the given costs (any
/// non-negative unit, one per global row) into `size` contiguous blocks of nearly equal
/// cost: rank r starts at the first row whose cost prefix reaches r/size of the total;
/// every rank keeps at least one row. The same costs give the same split on every rank.
pub fn balanced_starts(cost: &[f64], size: usize) -> Vec<usize> {
    let n = cost.len();
    assert!(size >= 1 && n >= size, "need at least one row per rank");
    let total: f64 = cost.iter().sum();
    let mut starts = Vec::with_capacity(size + 1);
    starts.push(0);
    let mut prefix = 0.0;
    let mut y = 0;
    for r in 1..size {
        let target = total * r as f64 / size as f64;
        // Rows left for the ranks after this one: at least one each.
        let latest = n - (size - r);
        while y < latest && (prefix + cost[y] <= target || y < starts[r - 1] + 1) {
            prefix += cost[y];
            y += 1;
        }
        // Cut on whichever side of row y leaves the block closer to the target.
        if y < latest && y > starts[r - 1] + 1 && target - prefix > prefix + cost[y] - target {
            prefix += cost[y];
            y += 1;
        }
        starts.push(y.max(starts[r - 1] + 1));
    }
    starts.push(n);
    starts
}

/// The largest block cost of `starts` over the mean (1 = perfectly balanced).
pub fn imbalance(cost: &[f64], starts: &[usize]) -> f64 {
    let total: f64 = cost.iter().sum();
    let size = starts.len() - 1;
    let worst = starts
        .windows(2)
        .map(|w| cost[w[0]..w[1]].iter().sum::<f64>())
        .fold(0.0, f64::max);
    if total > 0.0 {
        worst * size as f64 / total
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uneven_splits_cover_every_row_once() {
        for ny in 1..40 {
            for size in 1..=ny.min(7) {
                let mut next = 0;
                for r in 0..size {
                    let (y0, n) = split_rows(ny, size, r);
                    assert_eq!(y0, next);
                    assert!(n >= ny / size && n <= ny / size + 1);
                    let d = Decomposition::new(ny, size, r, false);
                    for y in y0..y0 + n {
                        assert_eq!(d.owner_of_row(y), r);
                    }
                    next += n;
                }
                assert_eq!(next, ny);
            }
        }
    }

    #[test]
    fn balanced_split_equalises_cost_and_keeps_a_row_each() {
        // 100 rows of cost 1, rows 60..80 cost 5 more each: total 200.
        let mut cost = vec![1.0; 100];
        for c in &mut cost[60..80] {
            *c += 5.0;
        }
        let s = balanced_starts(&cost, 2);
        assert_eq!(s.len(), 3);
        let lo: f64 = cost[..s[1]].iter().sum();
        assert!(
            (lo - 100.0).abs() <= 6.0,
            "split {s:?}: lower block cost {lo}"
        );
        assert!(imbalance(&cost, &s) < 1.03);
        let d = Decomposition::with_starts(s.clone(), 1, false);
        assert_eq!(d.owner_of_row(s[1] - 1), 0);
        assert_eq!(d.owner_of_row(s[1]), 1);
        assert_eq!(d.rows_of(1), (s[1], 100 - s[1]));
        // All the cost in one row: the others still get one row each.
        let mut spike = vec![0.0; 5];
        spike[0] = 1.0;
        let s = balanced_starts(&spike, 3);
        assert_eq!(s, vec![0, 1, 2, 5]);
        // Equal costs: blocks within one row of each other.
        for size in 1..=7 {
            let s = balanced_starts(&[1.0; 23], size);
            let n: Vec<usize> = s.windows(2).map(|w| w[1] - w[0]).collect();
            assert!(
                n.iter().all(|&k| k == 23 / size || k == 23 / size + 1),
                "{n:?}"
            );
        }
    }
}
