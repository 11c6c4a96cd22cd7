//! Which kernels a CPU runs: detected once at run time, or chosen (for tests and benches).

use super::kernels::{self, Elem, Kernel};
use half::f16;

/// An instruction set the products have kernels for. All give the same bits (see
/// [`kernels`]); they differ in speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F + BW: a 12 × 32 tile.
    Avx512,
    /// AVX2 + FMA + F16C: a 6 × 16 tile (5 × 16 for short products).
    Avx2,
    /// aarch64's NEON with the ARMv8.6 matrix multiply (I8MM): NEON's kernels, int8 through
    /// `SMMLA`.
    NeonI8mm,
    /// aarch64's NEON with the ARMv8.2 dot product: NEON's kernels, int8 through `SDOT`.
    NeonDot,
    /// aarch64's NEON: a 6 × 16 tile of four-lane fused multiply-adds (f16 weights: portable).
    Neon,
    /// Any CPU: a 4 × 16 tile of plain loops.
    Portable,
}

impl Isa {
    /// The fastest instruction set this CPU has (`MOFUSION_ISA=avx512|avx2|neon-i8mm|neon-dot|neon|portable` picks a
    /// slower one, for comparisons).
    pub fn detect() -> Isa {
        let best = Isa::available()[0];
        match std::env::var("MOFUSION_ISA").ok().and_then(|v| Isa::from_name(&v)) {
            Some(isa) if isa.supported() => isa,
            _ => best,
        }
    }

    /// Every instruction set this CPU can run, fastest first.
    pub fn available() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::NeonI8mm, Isa::NeonDot, Isa::Neon, Isa::Portable]
            .into_iter()
            .filter(|i| i.supported())
            .collect()
    }

    pub fn from_name(name: &str) -> Option<Isa> {
        match name.trim() {
            "avx512" => Some(Isa::Avx512),
            "avx2" => Some(Isa::Avx2),
            "neon-i8mm" => Some(Isa::NeonI8mm),
            "neon-dot" => Some(Isa::NeonDot),
            "neon" => Some(Isa::Neon),
            "portable" => Some(Isa::Portable),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::NeonI8mm => "neon-i8mm",
            Isa::NeonDot => "neon-dot",
            Isa::Neon => "neon",
            Isa::Portable => "portable",
        }
    }

    /// Whether this CPU can run the kernels.
    pub fn supported(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    && std::arch::is_x86_feature_detected!("f16c")
            }
            #[cfg(target_arch = "aarch64")]
            Isa::Neon => std::arch::is_aarch64_feature_detected!("neon"),
            #[cfg(target_arch = "aarch64")]
            Isa::NeonI8mm => {
                std::arch::is_aarch64_feature_detected!("neon") && std::arch::is_aarch64_feature_detected!("i8mm")
            }
            #[cfg(target_arch = "aarch64")]
            Isa::NeonDot => {
                std::arch::is_aarch64_feature_detected!("neon") && std::arch::is_aarch64_feature_detected!("dotprod")
            }
            _ => false,
        }
    }

    /// Rows of a tile for a product of `m` rows: the full tile, or (AVX-512, AVX2) the short one
    /// when its strips cost less (a strip costs its rows plus [`STRIP_COST`] rows' worth:
    /// loading B and writing C). Either gives the same bits; only the speed differs.
    pub fn mr_for(self, m: usize) -> usize {
        let full = self.mr();
        if let Some(short) = self.mr_short() {
            let cost = |mr: usize| m.div_ceil(mr) * (mr + STRIP_COST);
            if cost(short) < cost(full) {
                return short;
            }
        }
        full
    }

    /// The strips of a block of `rows` rows in tiles of `mr` rows ([`Isa::mr_for`]): those of
    /// [`Isa::mixed_strips`], or `mr` rows each.
    pub fn strips(self, mr: usize, rows: usize) -> Strips {
        self.mixed_strips(mr, rows).unwrap_or(Strips { big: mr, small: mr, bigs: rows.div_ceil(mr), smalls: 0 })
    }

    /// Full tiles then short ones covering `rows` rows exactly, when that costs less (by
    /// [`STRIP_COST`]) than strips of `mr` rows alone, the last of which computes rows it
    /// drops (38 rows as 3 × 6 + 4 × 5 rather than 7 × 6).
    pub fn mixed_strips(self, mr: usize, rows: usize) -> Option<Strips> {
        let (big, small) = (self.mr(), self.mr_short()?);
        if rows.is_multiple_of(mr) {
            return None;
        }
        let cost = |strips: usize, r: usize| strips * (r + STRIP_COST);
        let uniform = cost(rows.div_ceil(mr), mr);
        (0..=rows / big)
            .rev()
            .filter(|bigs| (rows - bigs * big).is_multiple_of(small))
            .map(|bigs| Strips { big, small, bigs, smalls: (rows - bigs * big) / small })
            .find(|p| cost(p.bigs, big) + cost(p.smalls, small) < uniform)
    }

    /// Rows of the shorter tile, where the instruction set has one.
    pub(crate) fn mr_short(self) -> Option<usize> {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Some(kernels::x86::AVX512_MR_SHORT),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => Some(kernels::x86::AVX2_MR_SHORT),
            _ => None,
        }
    }

    /// Rows of the full tile.
    pub fn mr(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => kernels::x86::AVX512_MR,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => kernels::x86::AVX2_MR,
            #[cfg(target_arch = "aarch64")]
            Isa::Neon | Isa::NeonDot | Isa::NeonI8mm => kernels::arm::NEON_MR,
            _ => kernels::PORTABLE_MR,
        }
    }

    /// The int8 × 16-bit kernel for tiles of `mr` rows ([`Isa::mr_for`]; AVX-512 takes
    /// `vpdpwssd` when the CPU has VNNI: the same integers).
    pub fn kernel_int8(self, mr: usize) -> super::int8::KernelQ {
        #[cfg(target_arch = "x86_64")]
        let short = Some(mr) == self.mr_short();
        #[cfg(not(target_arch = "x86_64"))]
        let _ = mr;
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if std::arch::is_x86_feature_detected!("avx512vnni") => {
                if short {
                    super::int8::x86::avx512_vnni_short
                } else {
                    super::int8::x86::avx512_vnni
                }
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if short => super::int8::x86::avx512_short,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => super::int8::x86::avx512,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 if short => super::int8::x86::avx2_short,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => super::int8::x86::avx2,
            #[cfg(target_arch = "aarch64")]
            Isa::NeonI8mm => super::int8::mmla::neon_i8mm,
            #[cfg(target_arch = "aarch64")]
            Isa::NeonDot => super::int8::arm::neon_dot,
            #[cfg(target_arch = "aarch64")]
            Isa::Neon => super::int8::arm::neon,
            _ => super::int8::portable,
        }
    }

    /// How [`Isa::kernel_int8`]'s kernel wants a panel: as the panels are (`None`), or
    /// regrouped by this function into a buffer (`(panel, pairs, buffer) → regrouped`), once
    /// per panel and k block, for every strip of a row block.
    pub fn regroup_int8(self) -> Option<super::int8::Regroup> {
        match self {
            #[cfg(target_arch = "aarch64")]
            Isa::NeonI8mm => Some(super::int8::mmla::octets),
            _ => None,
        }
    }

    /// An f32 kernel for B of at most `n` columns in panels narrower than [`Isa::nr`], when
    /// this instruction set has one for tiles of `mr` rows: `(panel width, kernel)`. The same
    /// bits as the full-width kernel (each element's chain is the same).
    pub fn narrow_f32(self, mr: usize, n: usize) -> Option<(usize, Kernel<f32>)> {
        #[cfg(target_arch = "x86_64")]
        if self == Isa::Avx512 && n <= kernels::x86::AVX512_NR_NARROW {
            let k: Kernel<f32> = match mr {
                kernels::x86::AVX512_MR => kernels::x86::avx512_f32_narrow,
                kernels::x86::AVX512_MR_SHORT => kernels::x86::avx512_f32_short_narrow,
                _ => return None,
            };
            return Some((kernels::x86::AVX512_NR_NARROW, k));
        }
        let _ = (mr, n);
        None
    }

    /// Columns of a tile: the width of B's packed panels.
    pub fn nr(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => kernels::x86::AVX512_NR,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => kernels::x86::AVX2_NR,
            #[cfg(target_arch = "aarch64")]
            Isa::Neon | Isa::NeonDot | Isa::NeonI8mm => kernels::arm::NEON_NR,
            _ => kernels::PORTABLE_NR,
        }
    }
}

/// How a block's rows are cut into strips: `bigs` strips of `big` rows, then `smalls` of
/// `small` ([`Isa::strips`]; a last strip may run past the rows, its extra rows computed and
/// dropped, only when the strips are all of one height).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Strips {
    pub big: usize,
    pub small: usize,
    pub bigs: usize,
    pub smalls: usize,
}

impl Strips {
    pub fn count(&self) -> usize {
        self.bigs + self.smalls
    }

    /// Rows of strip `s`.
    pub fn height(&self, s: usize) -> usize {
        if s < self.bigs {
            self.big
        } else {
            self.small
        }
    }

    /// Rows before strip `s`.
    pub fn above(&self, s: usize) -> usize {
        s.min(self.bigs) * self.big + s.saturating_sub(self.bigs) * self.small
    }
}

/// A strip's fixed cost in rows' worth of work, for [`Isa::mr_for`] (measured: 15-row
/// products run 1.6× faster in two 8-row strips than in 12 + 3, 60-row ones slower in 8s).
const STRIP_COST: usize = 4;

/// The kernel of each instruction set for one element type of B.
pub trait KernelFor: Elem {
    /// The kernel for tiles of `mr` rows ([`Isa::mr_for`]).
    fn kernel(isa: Isa, mr: usize) -> Kernel<Self>;
}

macro_rules! kernel_for {
    ($t:ty, $avx512:ident, $avx512_short:ident, $avx2:ident, $avx2_short:ident, $neon:expr) => {
        impl KernelFor for $t {
            fn kernel(isa: Isa, mr: usize) -> Kernel<$t> {
                // the row count only picks between x86 kernels
                #[cfg(not(target_arch = "x86_64"))]
                let _ = mr;
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 if mr == kernels::x86::AVX512_MR_SHORT => kernels::x86::$avx512_short,
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => kernels::x86::$avx512,
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 if mr == kernels::x86::AVX2_MR_SHORT => kernels::x86::$avx2_short,
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => kernels::x86::$avx2,
                    #[cfg(target_arch = "aarch64")]
                    Isa::Neon | Isa::NeonDot | Isa::NeonI8mm => $neon,
                    _ => kernels::portable::<$t>,
                }
            }
        }
    };
}

kernel_for!(f32, avx512_f32, avx512_f32_short, avx2_f32, avx2_f32_short, kernels::arm::neon_f32);
kernel_for!(f16, avx512_f16, avx512_f16_short, avx2_f16, avx2_f16_short, neon_f16);

/// NEON's f16 kernel: the portable one at NEON's tile (its f16 → f32 vector conversion is not
/// in stable Rust).
#[cfg(target_arch = "aarch64")]
unsafe fn neon_f16(s: &kernels::Strip, b: *const f16, kc: usize, t: &kernels::Tile) {
    kernels::tile_loop::<f16, { kernels::arm::NEON_MR }, { kernels::arm::NEON_NR }>(s, b, kc, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_products_take_the_short_tile() {
        // the conformance suite's m = 1, 3, 4 and 15 run the short AVX-512 kernels
        #[cfg(target_arch = "x86_64")]
        {
            let picks: Vec<usize> = [1, 3, 4, 15, 17, 30, 60, 120].map(|m| Isa::Avx512.mr_for(m)).to_vec();
            assert_eq!(picks, [8, 8, 8, 8, 12, 12, 12, 12]);
            let picks: Vec<usize> = [1, 3, 5, 13, 14, 15, 28, 30, 60, 120].map(|m| Isa::Avx2.mr_for(m)).to_vec();
            assert_eq!(picks, [5, 5, 5, 5, 5, 5, 6, 6, 6, 6]);
        }
        assert_eq!(Isa::Portable.mr_for(15), 4);
    }

    #[test]
    fn rows_two_heights_cover_exactly_are_cut_into_both() {
        let plan = |isa: Isa, mr, rows| {
            let p = isa.strips(mr, rows);
            (p.bigs, p.big, p.smalls, p.small)
        };
        #[cfg(target_arch = "x86_64")]
        {
            // 38 = 3 × 6 + 4 × 5, 16 = 6 + 2 × 5, 12 rows of a 5-row product as 2 × 6
            assert_eq!(plan(Isa::Avx2, 6, 38), (3, 6, 4, 5));
            assert_eq!(plan(Isa::Avx2, 6, 16), (1, 6, 2, 5));
            assert_eq!(plan(Isa::Avx2, 5, 12), (2, 6, 0, 5));
            // a multiple of the tile, or rows no two heights cover: one height
            assert_eq!(plan(Isa::Avx2, 6, 36), (6, 6, 0, 6));
            assert_eq!(plan(Isa::Avx2, 5, 13), (3, 5, 0, 5));
            assert_eq!(plan(Isa::Avx512, 12, 20), (1, 12, 1, 8));
            let p = Isa::Avx2.strips(6, 38);
            assert_eq!((0..p.count()).map(|s| (p.above(s), p.height(s))).next_back(), Some((33, 5)));
        }
        assert_eq!(plan(Isa::Portable, 4, 15), (4, 4, 0, 4));
    }
}
