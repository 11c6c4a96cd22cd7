//! Which kernels a CPU runs: detected once at run time, or chosen (for tests and benches).

use super::kernels::{self, Elem, Kernel};
use half::f16;

/// An instruction set the products have kernels for. All give the same bits (see
/// [`kernels`]); they differ in speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F + BW: a 12 × 32 tile.
    Avx512,
    /// AVX2 + FMA + F16C: a 6 × 16 tile.
    Avx2,
    /// Any CPU: a 4 × 16 tile of plain loops.
    Portable,
}

impl Isa {
    /// The fastest instruction set this CPU has (`MOFUSION_ISA=avx512|avx2|portable` picks a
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
        [Isa::Avx512, Isa::Avx2, Isa::Portable].into_iter().filter(|i| i.supported()).collect()
    }

    pub fn from_name(name: &str) -> Option<Isa> {
        match name.trim() {
            "avx512" => Some(Isa::Avx512),
            "avx2" => Some(Isa::Avx2),
            "portable" => Some(Isa::Portable),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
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
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Rows of a tile.
    pub fn mr(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => kernels::x86::AVX512_MR,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => kernels::x86::AVX2_MR,
            _ => kernels::PORTABLE_MR,
        }
    }

    /// The int8 × 16-bit kernel (AVX-512 takes `vpdpwssd` when the CPU has VNNI: the same
    /// integers).
    pub fn kernel_q16(self) -> super::q16::KernelQ {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 if std::arch::is_x86_feature_detected!("avx512vnni") => super::q16::x86::avx512_vnni,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => super::q16::x86::avx512,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => super::q16::x86::avx2,
            _ => super::q16::portable,
        }
    }

    /// Columns of a tile: the width of B's packed panels.
    pub fn nr(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => kernels::x86::AVX512_NR,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => kernels::x86::AVX2_NR,
            _ => kernels::PORTABLE_NR,
        }
    }
}

/// The kernel of each instruction set for one element type of B.
pub trait KernelFor: Elem {
    fn kernel(isa: Isa) -> Kernel<Self>;
}

macro_rules! kernel_for {
    ($t:ty, $avx512:ident, $avx2:ident) => {
        impl KernelFor for $t {
            fn kernel(isa: Isa) -> Kernel<$t> {
                match isa {
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => kernels::x86::$avx512,
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => kernels::x86::$avx2,
                    _ => kernels::portable::<$t>,
                }
            }
        }
    };
}

kernel_for!(f32, avx512_f32, avx2_f32);
kernel_for!(f16, avx512_f16, avx2_f16);
