//! The system allocator, asking the kernel for transparent huge pages on big blocks.
//!
//! This machine (like many) has THP in `madvise` mode, so without the hint a 10⁶-particle world
//! runs on 4 KiB pages and pays TLB misses on every neighbour gather. No crate does only
//! this (jemalloc/mimalloc would replace the allocator wholesale and add a C build), so it is
//! a thin wrapper over [`System`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, Ordering};

/// Off when the environment has `SPT_VCC_NO_HUGEPAGES` (set by `main` at start), for A/B runs.
pub static HUGE_PAGES: AtomicBool = AtomicBool::new(true);

/// [`System`] plus `madvise(MADV_HUGEPAGE)` on blocks of at least two huge pages.
pub struct HugePageAlloc;

const HUGE_PAGE: usize = 2 << 20;

fn advise(ptr: *mut u8, size: usize) {
    #[cfg(target_os = "linux")]
    if !ptr.is_null() && size >= 2 * HUGE_PAGE && HUGE_PAGES.load(Ordering::Relaxed) {
        let start = (ptr as usize).next_multiple_of(HUGE_PAGE);
        let end = (ptr as usize + size) & !(HUGE_PAGE - 1);
        if end > start {
            // SAFETY: [start, end) lies inside the block just allocated; the hint changes
            // neither its contents nor its validity, and a failure (EINVAL on kernels
            // without THP) is harmless, so the result is ignored.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (ptr, size);
}

// SAFETY: every call is forwarded to `System` with the same arguments; `advise` only adds a
// kernel hint on memory the caller now owns.
unsafe impl GlobalAlloc for HugePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded unchanged, under the caller's `GlobalAlloc::alloc` contract.
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded unchanged, under the caller's `alloc_zeroed` contract.
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged: `ptr` came from `System` (every block here does) with
        // this `layout`, by the caller's `dealloc` contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: forwarded unchanged: `ptr` came from `System` with `layout`, and
        // `new_size` is valid, by the caller's `realloc` contract.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}
