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

/// Windows of at most `window` frames covering `frames`, each overlapping the previous one by
/// `overlap` frames; lengths padded up to a multiple of `multiple`.
pub fn windows(frames: usize, window: usize, overlap: usize, multiple: usize) -> Vec<Window> {
    let mut out = Vec::new();
    let mut start = 0;
    loop {
        let len = window.min(frames - start);
        let held = if start == 0 { 0 } else { overlap };
        out.push(Window { start, len, padded: len.div_ceil(multiple) * multiple, held });
        if start + len >= frames {
            return out;
        }
        start += window - overlap;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
                Window { start: 270, len: 90, padded: 96, held: 30 },
            ]
        );
        for f in [121, 200, 1000, 1001] {
            let w = windows(f, 120, 30, 8);
            assert_eq!(w.last().map(|l| l.start + l.len), Some(f));
            assert!(w.iter().all(|x| x.len > x.held && x.padded <= 120));
        }
    }
}
