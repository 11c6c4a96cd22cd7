//! One block of memory for all of a model's packed matrices ([`Arena`]), 2 MB-aligned and
//! advised to Linux as transparent huge pages, and a packed matrix's view of its bytes in
//! one ([`Buf`]).
//!
//! A denoiser step streams every weight of the model once (30 MB for `small` in f32): in
//! 4 KB pages each page is a TLB miss (the second-level TLB maps 8 MB) and the hardware
//! prefetchers stop at each page's end; in 2 MB pages a step touches 15. Where the kernel
//! gives no huge pages (THP off, or not Linux) the arena is ordinary memory and nothing else
//! changes: the same bytes, the same products.

use bytemuck::Pod;
use core::ops::Deref;
use core::ptr::NonNull;
use std::alloc::{alloc, dealloc, handle_alloc_error, Layout};
use std::sync::Arc;

/// A huge page's bytes (x86-64's and AArch64's 2 MB with 4 KB base pages).
pub const HUGE_PAGE: usize = 2 << 20;

/// Alignment of every region handed out: a cache line (and every element type's).
pub const REGION_ALIGN: usize = 64;

/// `len` bytes for regions, from an address that is a multiple of [`HUGE_PAGE`] (a
/// multiple of [`REGION_ALIGN`] for less than a huge page: no padding for small models).
pub struct Arena {
    ptr: NonNull<u8>,
    layout: Layout,
    len: usize,
}

// SAFETY: the arena owns its bytes; shared references only read them
unsafe impl Send for Arena {}
unsafe impl Sync for Arena {}

impl Arena {
    /// `len` zeroed bytes, huge pages advised before they are first touched.
    pub fn new(len: usize) -> Arena {
        let align = if len >= HUGE_PAGE { HUGE_PAGE } else { REGION_ALIGN };
        let layout = Layout::from_size_align(len.max(1), align).expect("arena: size overflows");
        // SAFETY: the layout's size is not zero; the bytes are advised and then all written
        // (zeroed) before any is read
        let ptr = unsafe {
            let ptr = alloc(layout);
            let Some(ptr) = NonNull::new(ptr) else { handle_alloc_error(layout) };
            if align == HUGE_PAGE {
                // an allocation this large is its own mapping, untouched until written
                advise_huge(ptr.as_ptr(), len);
            }
            ptr.as_ptr().write_bytes(0, layout.size());
            ptr
        };
        Arena { ptr, layout, len }
    }

    /// Bytes held for regions.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Where the regions start in memory.
    pub fn address(&self) -> usize {
        self.ptr.as_ptr() as usize
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: len ≤ the allocation's size, all of it initialised (zeroed in `new`)
        unsafe { core::slice::from_raw_parts(self.ptr.as_ptr(), self.len) }
    }

    /// `count` elements of T from byte `at` (a multiple of [`REGION_ALIGN`]).
    pub fn slice<T: Pod>(&self, at: usize, count: usize) -> &[T] {
        bytemuck::cast_slice(&self.bytes()[at..at + count * size_of::<T>()])
    }

    /// [`Arena::slice`], writable.
    pub fn slice_mut<T: Pod>(&mut self, at: usize, count: usize) -> &mut [T] {
        // SAFETY: as in `bytes`, and `&mut self` makes this the only reference
        let bytes = unsafe { core::slice::from_raw_parts_mut(self.ptr.as_ptr(), self.len) };
        bytemuck::cast_slice_mut(&mut bytes[at..at + count * size_of::<T>()])
    }
}

impl Drop for Arena {
    fn drop(&mut self) {
        // SAFETY: allocated in `new` with this layout
        unsafe { dealloc(self.ptr.as_ptr(), self.layout) }
    }
}

/// Regions of `sizes` bytes laid out one after another, each at a multiple of
/// [`REGION_ALIGN`]: their offsets and the bytes they span.
pub fn layout(sizes: impl IntoIterator<Item = usize>) -> (Vec<usize>, usize) {
    let mut end = 0;
    let offsets = sizes
        .into_iter()
        .map(|s| {
            let at = end;
            end = (at + s).next_multiple_of(REGION_ALIGN);
            at
        })
        .collect();
    (offsets, end)
}

#[cfg(target_os = "linux")]
fn advise_huge(ptr: *mut u8, len: usize) {
    // <asm-generic/mman-common.h>; the same on every Linux architecture
    const MADV_HUGEPAGE: i32 = 14;
    extern "C" {
        fn madvise(addr: *mut core::ffi::c_void, len: usize, advice: i32) -> i32;
    }
    // SAFETY: madvise changes no memory contents and only advises on the range, which lies in
    // this process's own allocation (from a multiple of HUGE_PAGE; the kernel rounds the
    // length to whole pages, past the end only within the last page); a refusal (THP
    // disabled, an old kernel) leaves ordinary pages, so its result is ignored
    let _ = unsafe { madvise(ptr.cast(), len, MADV_HUGEPAGE) };
}

#[cfg(not(target_os = "linux"))]
fn advise_huge(_ptr: *mut u8, _len: usize) {}

/// A packed matrix's elements: `count` elements of T from byte `at` of a shared [`Arena`].
pub struct Buf<T> {
    pub arena: Arc<Arena>,
    pub at: usize,
    pub count: usize,
    pub elem: core::marker::PhantomData<T>,
}

impl<T: Pod> Deref for Buf<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        self.arena.slice(self.at, self.count)
    }
}

impl<T> core::fmt::Debug for Buf<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Buf({} elements at byte {})", self.count, self.at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::marker::PhantomData;

    #[test]
    fn regions_are_aligned_and_disjoint() {
        let (at, end) = layout([10, 64, 0, 1, 200]);
        assert_eq!(at, [0, 64, 128, 128, 192]);
        assert_eq!(end, 448);
    }

    #[test]
    fn an_arena_starts_on_a_huge_page_and_holds_what_is_written() {
        assert_eq!(Arena::new(1000).address() % REGION_ALIGN, 0);
        assert!(Arena::new(0).is_empty());
        let mut a = Arena::new(3 * HUGE_PAGE + 100);
        assert_eq!(a.address() % HUGE_PAGE, 0);
        assert_eq!(a.len(), 3 * HUGE_PAGE + 100);
        a.slice_mut::<f32>(64, 3).copy_from_slice(&[1.0, -2.0, 3.5]);
        a.slice_mut::<i8>(3 * HUGE_PAGE + 96, 4).copy_from_slice(&[1, -1, 127, -128]);
        let shared = Arc::new(a);
        let b: Buf<f32> = Buf { arena: shared.clone(), at: 64, count: 3, elem: PhantomData };
        assert_eq!(&*b, &[1.0, -2.0, 3.5]);
        let q: Buf<i8> = Buf { arena: shared, at: 3 * HUGE_PAGE + 96, count: 4, elem: PhantomData };
        assert_eq!(&*q, &[1, -1, 127, -128]);
    }
}
