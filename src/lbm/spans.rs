//! Column spans per interior row of a slab: the cells near the immersed particles, where
//! the macroscopic fields are computed and the IBM force field is non-zero.
//!
//! Built from boxes (one per particle), each row's spans sorted and merged, so the set of
//! cells does not depend on the order the boxes came in (nor on the decomposition, for
//! boxes given in global columns).

/// Gaps between a row's spans shorter than this (cells) are swept with the forced kernel
/// ([`RowSpans::runs`]).
/// Measured on the 500-polygon case (falling, 1 thread), sweep ms/step: 4.57 with no gap
/// closed, 3.7–4.0 with 8, 16, 32 or 64 (noise between them), 3.7–3.8 with every gap.
pub const SWEEP_GAP: usize = 32;

/// Disjoint, sorted column spans `[x0, x1)` of each interior row `0..ny`.
#[derive(Clone, Debug, Default)]
pub struct RowSpans {
    /// `start[y]..start[y + 1]` index the spans of row y.
    start: Vec<usize>,
    spans: Vec<(usize, usize)>,
    /// (row, x0, x1) of every box row, before merging.
    pending: Vec<(usize, usize, usize)>,
    /// Scratch of `finish`: the pending spans grouped by row.
    by_row: Vec<(usize, usize)>,
}

impl RowSpans {
    /// Start a new set (keeps the allocations).
    pub fn begin(&mut self) {
        self.pending.clear();
    }

    /// Add the cells `x0..x1` of rows `y0..y1`.
    pub fn add_box(&mut self, y0: usize, y1: usize, x0: usize, x1: usize) {
        if x0 < x1 {
            self.pending.extend((y0..y1).map(|y| (y, x0, x1)));
        }
    }

    /// Merge the boxes added since [`begin`](Self::begin) into the spans of rows `0..ny`
    /// (rows ≥ ny are dropped).
    pub fn finish(&mut self, ny: usize) {
        // Grouped by row with a counting pass (rows are few and known), each row's few
        // spans then sorted: a sort of all box rows at once was a visible part of the
        // coupled step. The same spans either way.
        self.start.clear();
        self.start.resize(ny + 2, 0);
        for &(y, _, _) in &self.pending {
            if y < ny {
                self.start[y + 2] += 1;
            }
        }
        for y in 2..ny + 2 {
            self.start[y] += self.start[y - 1];
        }
        // start[y + 1] is now the first slot of row y: filling moves it to row y's end.
        self.by_row.clear();
        self.by_row.resize(self.start[ny + 1], (0, 0));
        for &(y, a, b) in &self.pending {
            if y < ny {
                let k = &mut self.start[y + 1];
                self.by_row[*k] = (a, b);
                *k += 1;
            }
        }
        self.start.pop();
        self.spans.clear();
        for y in 0..ny {
            let row = &mut self.by_row[self.start[y]..self.start[y + 1]];
            row.sort_unstable();
            self.start[y] = self.spans.len();
            let first = self.spans.len();
            for &(a, b) in row.iter() {
                let in_row = self.spans.len() > first;
                match self.spans.last_mut() {
                    // Overlapping or adjacent to the last span of this row: extend it.
                    Some(last) if in_row && a <= last.1 => last.1 = last.1.max(b),
                    _ => self.spans.push((a, b)),
                }
            }
        }
        self.start[ny] = self.spans.len();
    }

    /// Number of rows.
    pub fn ny(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// The spans of row y.
    pub fn row(&self, y: usize) -> &[(usize, usize)] {
        &self.spans[self.start[y]..self.start[y + 1]]
    }

    /// The spans of row y with every gap shorter than `gap` cells closed: runs `[a, b)`
    /// that cover the spans of the row and the short gaps between them, in order.
    ///
    /// The sweeps run their forced kernel over these runs: a cell in a closed gap has a
    /// zero force field, and Guo's terms of a zero force are exact zeros, so it gets the
    /// same bits as from the unforced kernel, while a row cut into many short pieces
    /// (one per nearby particle) cost more in kernel calls and unvectorised loop ends
    /// than the forcing arithmetic on the gap's cells.
    pub fn runs(&self, y: usize, gap: usize) -> Runs<'_> {
        Runs {
            spans: self.row(y),
            gap,
        }
    }

    /// Cells covered.
    pub fn cells(&self) -> usize {
        self.spans.iter().map(|(a, b)| b - a).sum()
    }

    /// The first row with a cell of `self` outside `outer` (same rows), if any.
    pub fn first_row_outside(&self, outer: &RowSpans) -> Option<usize> {
        (0..self.ny()).find(|&y| {
            self.row(y).iter().any(|&(a, b)| {
                y >= outer.ny() || !outer.row(y).iter().any(|&(c, d)| c <= a && b <= d)
            })
        })
    }

    /// Every span as (row, x0, x1), row by row.
    pub fn iter(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..self.ny()).flat_map(move |y| self.row(y).iter().map(move |&(a, b)| (y, a, b)))
    }
}

/// The runs of [`RowSpans::runs`].
#[derive(Clone, Debug)]
pub struct Runs<'a> {
    spans: &'a [(usize, usize)],
    gap: usize,
}

impl Iterator for Runs<'_> {
    type Item = (usize, usize);

    fn next(&mut self) -> Option<(usize, usize)> {
        let (&(a, mut b), mut rest) = self.spans.split_first()?;
        while let Some((&(c, d), tail)) = rest.split_first() {
            if c >= b + self.gap {
                break;
            }
            b = d;
            rest = tail;
        }
        self.spans = rest;
        Some((a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_close_the_gaps_shorter_than_asked_and_keep_the_others() {
        let mut s = RowSpans::default();
        s.begin();
        s.add_box(0, 1, 2, 5);
        s.add_box(0, 1, 7, 9); // gap 2 after the first
        s.add_box(0, 1, 20, 22); // gap 11
        s.add_box(0, 1, 25, 30); // gap 3
        s.finish(2);
        let runs = |g| s.runs(0, g).collect::<Vec<_>>();
        assert_eq!(runs(0), vec![(2, 5), (7, 9), (20, 22), (25, 30)]);
        assert_eq!(runs(3), vec![(2, 9), (20, 22), (25, 30)]);
        assert_eq!(runs(4), vec![(2, 9), (20, 30)]);
        assert_eq!(runs(12), vec![(2, 30)]);
        assert_eq!(s.runs(1, 12).count(), 0, "a row without spans has no runs");
    }

    #[test]
    fn first_row_outside_finds_cells_beyond_the_outer_spans() {
        let mut outer = RowSpans::default();
        outer.begin();
        outer.add_box(1, 4, 2, 8);
        outer.add_box(2, 3, 10, 12);
        outer.finish(5);
        let mut inner = RowSpans::default();
        inner.begin();
        inner.add_box(1, 4, 3, 8);
        inner.add_box(2, 3, 10, 11);
        inner.finish(5);
        assert_eq!(inner.first_row_outside(&outer), None);
        // One cell past the outer span on row 3; a span bridging two outer spans on row 2.
        inner.begin();
        inner.add_box(3, 4, 7, 9);
        inner.finish(5);
        assert_eq!(inner.first_row_outside(&outer), Some(3));
        inner.begin();
        inner.add_box(2, 3, 7, 11);
        inner.finish(5);
        assert_eq!(inner.first_row_outside(&outer), Some(2));
        // A row outer does not cover at all.
        inner.begin();
        inner.add_box(0, 1, 3, 4);
        inner.finish(5);
        assert_eq!(inner.first_row_outside(&outer), Some(0));
    }

    #[test]
    fn boxes_merge_per_row_in_any_order() {
        let mut a = RowSpans::default();
        a.begin();
        a.add_box(1, 3, 10, 20);
        a.add_box(2, 4, 15, 30);
        a.add_box(2, 3, 40, 45);
        a.add_box(0, 1, 30, 31);
        a.finish(4);
        let mut b = RowSpans::default();
        b.begin();
        b.add_box(0, 1, 30, 31);
        b.add_box(2, 3, 40, 45);
        b.add_box(2, 4, 15, 30);
        b.add_box(1, 3, 10, 20);
        b.finish(4);
        let want = vec![
            (0, 30, 31),
            (1, 10, 20),
            (2, 10, 30),
            (2, 40, 45),
            (3, 15, 30),
        ];
        assert_eq!(a.iter().collect::<Vec<_>>(), want);
        assert_eq!(b.iter().collect::<Vec<_>>(), want);
        assert_eq!(a.cells(), 1 + 10 + 20 + 5 + 15);
    }

    #[test]
    fn adjacent_spans_join_and_rows_beyond_are_dropped() {
        let mut s = RowSpans::default();
        s.begin();
        s.add_box(0, 5, 0, 4);
        s.add_box(0, 5, 4, 8);
        s.finish(2);
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![(0, 0, 8), (1, 0, 8)]);
    }
}
