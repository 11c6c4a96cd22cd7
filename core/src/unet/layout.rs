//! The U-Net's shape as one list of stages in forward order: the weights are loaded, the
//! memory is planned and the forward runs from this list, so the order of levels and
//! cross-modal blocks is written once.

use crate::config::{Config, MAX_LEVELS};

/// Cross-modal blocks of the deepest U-Net: 2 per down level, 1 in the middle, 2 per up level.
pub const MAX_BLOCKS: usize = 4 * MAX_LEVELS - 1;

/// Stages of the deepest U-Net: L down levels, the middle, L − 1 up levels.
pub const MAX_STAGES: usize = 2 * MAX_LEVELS;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StageKind {
    /// `downs.{index}`: ResBlock → block → ResBlock → block → (skip) → stride-2 Conv1d.
    Down,
    /// `mid_block1` → `mid_attn` → `mid_block2`.
    Mid,
    /// `ups.{index}`: concat(x, skip) → ResBlock → block → ResBlock → block → ConvTranspose1d.
    Up,
}

/// One stage of the U-Net.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stage {
    pub kind: StageKind,
    /// The index in the tensor names (`downs.l`, `ups.u`; 0 for the middle).
    pub index: usize,
    /// The resolution it runs at: frames n / 2^level.
    pub level: usize,
    /// Width of its input (for an up stage, the concatenation of x and the skip).
    pub input: usize,
    /// Width of its ResBlocks and cross-modal blocks.
    pub width: usize,
    /// Down: its output is kept as the skip of `level`; Up: it joins the skip of `level`.
    pub skip: bool,
    /// Down: a stride-2 Conv1d follows; Up: a stride-2 ConvTranspose1d follows.
    pub resample: bool,
    /// Its cross-modal blocks (2, or 1 in the middle) and the first one's index in forward order.
    pub blocks: usize,
    pub first_block: usize,
}

/// The stages of `cfg` in forward order.
pub fn stages(cfg: &Config) -> heapless::Vec<Stage, MAX_STAGES> {
    let levels = cfg.levels();
    let mut v = heapless::Vec::new();
    let mut block = 0;
    let mut push = |v: &mut heapless::Vec<Stage, MAX_STAGES>, mut s: Stage| {
        s.first_block = block;
        block += s.blocks;
        let _ = v.push(s);
    };
    for l in 0..levels {
        let input = if l == 0 { cfg.channels } else { cfg.width(l - 1) };
        let skip = l >= 1 || cfg.level0_skip;
        let s = Stage {
            kind: StageKind::Down,
            index: l,
            level: l,
            input,
            width: cfg.width(l),
            skip,
            resample: l + 1 < levels,
            blocks: 2,
            first_block: 0,
        };
        push(&mut v, s);
    }
    let deep = cfg.width(levels - 1);
    let mid = Stage {
        kind: StageKind::Mid,
        index: 0,
        level: levels - 1,
        input: deep,
        width: deep,
        skip: false,
        resample: false,
        blocks: 1,
        first_block: 0,
    };
    push(&mut v, mid);
    for (u, l) in (1..levels).rev().enumerate() {
        let s = Stage {
            kind: StageKind::Up,
            index: u,
            level: l,
            input: 2 * cfg.width(l),
            width: cfg.width(l - 1),
            skip: true,
            resample: true,
            blocks: 2,
            first_block: 0,
        };
        push(&mut v, s);
    }
    v
}

/// `(level, width)` of every cross-modal block in forward order.
pub fn block_order(cfg: &Config) -> heapless::Vec<(usize, usize), MAX_BLOCKS> {
    let mut v = heapless::Vec::new();
    for s in stages(cfg) {
        for _ in 0..s.blocks {
            let _ = v.push((s.level, s.width));
        }
    }
    v
}

/// Frames of a stage's input and of its output (after its resampling).
pub(crate) fn frames_of(s: &Stage, n: usize) -> (usize, usize) {
    let here = n >> s.level;
    let out = match (s.kind, s.resample) {
        (StageKind::Down, true) => here.div_ceil(2),
        (StageKind::Up, true) => here * 2,
        _ => here,
    };
    (here, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Conditioning;

    #[test]
    fn stages_follow_the_forward_order() {
        let cfg = Config::tiny(Conditioning::None);
        let s = stages(&cfg);
        let kinds: heapless::Vec<(StageKind, usize, usize), 12> =
            s.iter().map(|s| (s.kind, s.index, s.level)).collect();
        use StageKind::*;
        assert_eq!(
            kinds.as_slice(),
            &[(Down, 0, 0), (Down, 1, 1), (Down, 2, 2), (Down, 3, 3), (Mid, 0, 3), (Up, 0, 3), (Up, 1, 2), (Up, 2, 1)]
        );
        // up level u = 0 joins the skip of level 3 (width 64) to x (64) and outputs d_2 = 32
        assert_eq!((s[5].input, s[5].width), (128, 32));
        let blocks = block_order(&cfg);
        assert_eq!(blocks.len(), 15);
        assert_eq!(&blocks[..3], &[(0, 8), (0, 8), (1, 16)]);
        assert_eq!(blocks[8], (3, 64)); // the middle
        assert_eq!(blocks[14], (1, 8)); // the last up level, at level 1, width d_0
        assert!(!s[0].skip);
        let mut skip0 = cfg.clone();
        skip0.level0_skip = true;
        assert!(stages(&skip0)[0].skip);
    }
}
