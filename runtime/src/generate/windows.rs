//! How a long request is cut into overlapping windows.

/// One window: output frames `start .. start + len`, run padded to `padded` frames; its first
/// `held` frames are the previous window's last ones, held by the mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub start: usize,
    pub len: usize,
    pub padded: usize,
    pub held: usize,
}

/// Windows of `window` frames covering `frames`, each overlapping the previous one by `overlap`
/// frames, except the last, which ends at the last frame and is as long as the others: it
/// starts earlier and holds every frame it shares with the one before. (A short last window
/// would ask the model for a whole motion in less time than it was trained on, and it makes
/// one: a walk's last 3 s ran 35 % faster.) Lengths padded up to a multiple of `multiple`
/// (computed, not stored, so a generation allocates nothing for them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Windows {
    pub frames: usize,
    pub window: usize,
    pub overlap: usize,
    pub multiple: usize,
}

impl Windows {
    /// How many windows cover the frames (at least one).
    pub fn count(&self) -> usize {
        if self.frames <= self.window {
            1
        } else {
            1 + (self.frames - self.overlap - 1) / (self.window - self.overlap)
        }
    }

    /// Window `i` (below [`Windows::count`]).
    pub fn get(&self, i: usize) -> Window {
        let step = self.window - self.overlap;
        let regular = i * step;
        let (start, held) = if i == 0 {
            (0, 0)
        } else if i + 1 == self.count() && self.frames - regular < self.window {
            // the last window, moved back to full length: it holds what the previous made
            let start = self.frames - self.window;
            (start, (i - 1) * step + self.window - start)
        } else {
            (regular, self.overlap)
        };
        let len = self.window.min(self.frames - start);
        Window { start, len, padded: len.div_ceil(self.multiple) * self.multiple, held }
    }

    /// The frames final once window `i` has run: up to the held half of the next window's
    /// overlap (the next window keeps them and cross-fades only the half after), or all.
    pub fn final_after(&self, i: usize) -> usize {
        if i + 1 < self.count() {
            let next = self.get(i + 1);
            next.start + next.held.div_ceil(2)
        } else {
            self.frames
        }
    }
}

/// Every window of [`Windows`], in order.
pub fn windows(frames: usize, window: usize, overlap: usize, multiple: usize) -> Vec<Window> {
    let w = Windows { frames, window, overlap, multiple };
    (0..w.count()).map(|i| w.get(i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_end_where_the_next_window_s_cross_fade_starts() {
        let w = Windows { frames: 360, window: 120, overlap: 30, multiple: 8 };
        let ends: Vec<usize> = (0..w.count()).map(|i| w.final_after(i)).collect();
        assert_eq!(ends, vec![105, 195, 270, 360]);
    }

    #[test]
    fn short_requests_are_one_padded_window() {
        assert_eq!(windows(50, 120, 30, 8), vec![Window { start: 0, len: 50, padded: 56, held: 0 }]);
    }

    #[test]
    fn long_requests_overlap_and_cover_every_frame() {
        let w = windows(360, 120, 30, 8);
        assert_eq!(
            w,
            vec![
                Window { start: 0, len: 120, padded: 120, held: 0 },
                Window { start: 90, len: 120, padded: 120, held: 30 },
                Window { start: 180, len: 120, padded: 120, held: 30 },
                Window { start: 240, len: 120, padded: 120, held: 60 },
            ]
        );
        for f in [121, 200, 1000, 1001] {
            let w = windows(f, 120, 30, 8);
            assert_eq!(w.last().map(|l| l.start + l.len), Some(f));
            // every window as long as the model's
            assert!(w.iter().all(|x| x.len == 120 && x.len > x.held && x.padded == 120));
            // each window starts inside the previous one, holds what they share, reaches past it
            assert!(w.windows(2).all(|p| p[1].start > p[0].start
                && p[1].held == p[0].start + p[0].len - p[1].start
                && p[1].start + p[1].len > p[0].start + p[0].len));
        }
    }
}
