//! How every product cuts C into the pool's tasks (the same policy for f32, int8 and
//! convolution taps; the partition never changes a result, only who computes it).
//!
//! With more than one thread, C's rows go in bands of whole strips, one a thread, when they
//! split evenly ([`bands`]; the pool's first thread takes tasks from the front and the second
//! from the back, so a thread writes the rows it wrote in the product before, which the next
//! product reads: across two core complexes a row written by the other core costs ~5 µs more
//! a 120 × 64 × 64 product, `--example split_locality`); else the column panels, over every
//! row, when those split evenly (15 rows in 10 + 5 would keep one thread waiting); else row
//! blocks × column groups, more tasks than threads; one thread takes the row blocks over every
//! column. A product whose rows must stay whole
//! (int8: each task quantises the rows it takes) cuts a band into no column groups.

use super::{uneven, Isa, MC_STRIPS, PARALLEL_WORK, TASKS_PER_THREAD};
use crate::engine::pool::Pool;
use core::ops::Range;

/// A product's tasks: which rows and column panels each takes, in strips of how many rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Split {
    /// Bands of `per` rows (one a thread) in strips of `mr`, each cut into `groups` column
    /// groups in band order.
    Bands { mr: usize, per: usize, groups: usize },
    /// Groups of `per` column panels over every row.
    Columns { per: usize },
    /// Row blocks × `groups` column groups.
    Blocks { groups: usize },
}

impl Split {
    /// The split of `m` rows (strips of `mr`, [`Isa::mr_for`]) × `panels` column panels for a
    /// product of `work` multiply-adds; `whole_rows` keeps every task's rows over all columns
    /// where the rows allow it.
    pub fn new(pool: &Pool, isa: Isa, mr: usize, m: usize, panels: usize, work: usize, whole_rows: bool) -> Split {
        let threads = if work < PARALLEL_WORK { 1 } else { pool.threads() };
        if threads == 1 {
            // one thread: the row blocks over every column (more calls would only cost)
            return Split::Blocks { groups: 1 };
        }
        if let Some((mr, per)) = bands(isa, mr, m, threads) {
            let groups = if whole_rows { 1 } else { TASKS_PER_THREAD.min(panels) };
            return Split::Bands { mr, per, groups };
        }
        if !uneven(threads, panels.div_ceil(threads), panels) {
            return Split::Columns { per: panels.div_ceil(threads) };
        }
        let blocks = m.div_ceil(mr * MC_STRIPS);
        let groups = if whole_rows { 1 } else { (threads * TASKS_PER_THREAD).div_ceil(blocks).max(threads) };
        Split::Blocks { groups: groups.clamp(1, panels.max(1)) }
    }

    /// `f(rows, panels, mr)` for every row block of every task (rows at most a row block of
    /// `mr`-row strips), on the pool.
    pub fn run(
        self,
        pool: &Pool,
        mr: usize,
        m: usize,
        panels: usize,
        f: &(dyn Fn(Range<usize>, Range<usize>, usize) + Sync),
    ) {
        let group = |g: usize, groups: usize| {
            // (the last groups may be empty when the panels are few)
            let per = panels.div_ceil(groups);
            (g * per).min(panels)..((g + 1) * per).min(panels)
        };
        let blocks = |rows: Range<usize>, cols: Range<usize>, mr: usize| {
            let mc = mr * MC_STRIPS;
            for r0 in rows.clone().step_by(mc) {
                f(r0..(r0 + mc).min(rows.end), cols.clone(), mr);
            }
        };
        match self {
            Split::Bands { mr, per, groups } => pool.run(m.div_ceil(per) * groups, &|t| {
                let (b, g) = (t / groups, t % groups);
                blocks(b * per..((b + 1) * per).min(m), group(g, groups), mr);
            }),
            Split::Columns { per } => pool.run(panels.div_ceil(per), &|t| {
                blocks(0..m, (t * per).min(panels)..((t + 1) * per).min(panels), mr);
            }),
            Split::Blocks { groups } => {
                let mc = mr * MC_STRIPS;
                pool.run(m.div_ceil(mc) * groups, &|t| {
                    let (rb, g) = (t / groups, t % groups);
                    f(rb * mc..(rb * mc + mc).min(m), group(g, groups), mr);
                })
            }
        }
    }
}

/// The strip height and rows a band takes, when `m` rows split into `threads` bands of whole
/// strips (of `mr` rows, else of the shorter tile) within a tenth of an even share
/// ([`uneven`]); None for one thread.
pub(super) fn bands(isa: Isa, mr: usize, m: usize, threads: usize) -> Option<(usize, usize)> {
    if threads < 2 {
        return None;
    }
    [Some(mr), isa.mr_short()].into_iter().flatten().find_map(|mr| {
        let per = m.div_ceil(mr).div_ceil(threads) * mr;
        (m.div_ceil(per) == threads && !uneven(threads, per, m)).then_some((mr, per))
    })
}

// AVX2's tiles: an x86 test
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// The row bands of the small model's products on two threads, AVX2's tiles (6 rows, 5 in
    /// the shorter): even splits by rows, the deep levels' 15 and 13 rows by columns.
    #[test]
    fn products_take_row_bands_where_the_rows_split_evenly() {
        let isa = Isa::Avx2;
        let two = |m| bands(isa, isa.mr_for(m), m, 2);
        assert_eq!(two(120), Some((6, 60)));
        assert_eq!(two(60), Some((6, 30)));
        assert_eq!(two(30), Some((5, 15)), "18 + 12 in strips of 6, so 15 + 15 in strips of 5");
        assert_eq!(two(304), Some((6, 156)), "156 + 148: within a tenth");
        assert_eq!(two(15), None, "10 + 5");
        assert_eq!(two(13), None);
        assert_eq!(bands(isa, 6, 120, 1), None);
    }
}
