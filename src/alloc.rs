//! The process's allocator: the system's, with large blocks marked for transparent huge
//! pages (`madvise(MADV_HUGEPAGE)`) on Linux.
//!
//! Why: loading a large scene first-touches a few hundred MiB (directives, meshes, BVH
//! build buffers), and with 4 KiB pages the kernel's page-fault path is a sizeable part of
//! the load. Kernels set to `madvise` (Debian's default) only back memory with 2 MiB pages
//! when asked. Smaller blocks are left alone: most come from the heap that malloc reuses.
//! (glibc's `glibc.malloc.hugetlb=1` tunable also advises that heap, but it can only be set
//! in the environment before the process starts.) The advice is only advice: if the kernel
//! declines, nothing changes. [`configure_malloc`] also makes malloc keep freed memory for
//! reuse. The figures behind these choices: MEASUREMENTS.md.

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks at least this large are advised (smaller ones cannot hold a whole huge page).
const HUGE_PAGE: usize = 2 << 20;

/// `System`, plus huge-page advice for large blocks; install it in a binary with
/// `#[global_allocator]`.
pub struct HugePageAlloc;

// SAFETY: every call forwards to `System` with the same arguments; `advise` only passes
// whole huge pages that lie inside the block just returned.
unsafe impl GlobalAlloc for HugePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

/// Tells glibc's malloc to keep freed memory for reuse: blocks up to 32 MiB come from its
/// heap instead of their own mappings, and the heap is not trimmed below 1 GiB. Call once at
/// the start of `main`, before the large allocations.
///
/// Why: with the defaults every large block freed during a load (parse buffers, directive
/// lists, shape arrays, build scratch) goes back to the kernel, and the next one is faulted
/// in again, page by page. Keeping them costs a few MiB of peak memory.
pub fn configure_malloc() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes malloc's tuning parameters; both are documented ones.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

/// How much of its malloc arena the main thread prepares ([`prepare_thread_heap`]).
pub const MAIN_THREAD_HEAP: usize = 120 << 20;
/// How much each worker thread prepares (within the first of glibc's 64 MiB thread heaps).
pub const WORKER_THREAD_HEAP: usize = 30 << 20;

/// Grows the calling thread's malloc arena by about `bytes`, advises that memory for
/// transparent huge pages and frees it again; it stays in the arena (see
/// [`configure_malloc`], which must be called first) for the thread's later allocations.
/// Call it at the start of `main` and of each worker thread (rayon's `start_handler`).
///
/// Why: [`HugePageAlloc`] only advises blocks of 2 MiB or more, and most of a load's memory
/// comes in smaller blocks (meshes, directive lists, build buffers), each 4 KiB page of
/// them faulted in on its own (fault, zeroing, cgroup charge). The price is a little peak
/// memory: a huge page is faulted in whole. Only virtual memory is reserved; nothing is
/// touched here.
pub fn prepare_thread_heap(bytes: usize) {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // Just below the 32 MiB mmap threshold, so that malloc carves them from the arena's
        // heap rather than mapping them apart (a mapping would be returned on free).
        const BLOCK: usize = 30 << 20;
        // The first MiB of the arena stay on small pages: a small scene's few MiB would
        // otherwise fault in whole huge pages, and its peak memory rise above pbrt-v3's
        // (the sizes tried: MEASUREMENTS.md, "Memory and page faults").
        const UNADVISED: usize = 6 << 20;
        let (Ok(layout), Ok(low)) = (Layout::from_size_align(BLOCK, 16), Layout::from_size_align(UNADVISED, 16)) else {
            return;
        };
        // SAFETY: plain malloc/free of blocks of the two layouts, each freed once with its
        // own; `advise` only changes the advice of whole pages inside each live block.
        unsafe {
            // (black_box: an allocation that is only freed may be removed by the optimiser.)
            let first = std::hint::black_box(System.alloc(low));
            let blocks: Vec<*mut u8> = (0..bytes.div_ceil(BLOCK)).map(|_| System.alloc(layout)).collect();
            for &p in &blocks {
                advise(p, BLOCK);
            }
            for p in blocks.into_iter().filter(|p| !p.is_null()) {
                System.dealloc(p, layout);
            }
            if !first.is_null() {
                System.dealloc(first, low);
            }
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    let _ = bytes;
}

/// Advises the 2 MiB-aligned pages inside `[p, p + size)`.
#[inline]
fn advise(p: *mut u8, size: usize) {
    if p.is_null() || size < HUGE_PAGE {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        let start = (p as usize).next_multiple_of(HUGE_PAGE);
        let end = (p as usize + size) / HUGE_PAGE * HUGE_PAGE;
        if end > start {
            // SAFETY: the range lies inside a live allocation of ours; MADV_HUGEPAGE
            // changes how it is backed, never its contents.
            unsafe { libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_and_small_blocks_round_trip() {
        // The allocator must behave as System does: contents kept across realloc, zeroed
        // blocks zero.
        configure_malloc();
        let a = HugePageAlloc;
        for size in [16, HUGE_PAGE - 1, HUGE_PAGE, 3 * HUGE_PAGE + 12345] {
            let l = Layout::from_size_align(size, 64).unwrap();
            unsafe {
                let p = a.alloc_zeroed(l);
                assert!(!p.is_null());
                assert!(std::slice::from_raw_parts(p, size).iter().all(|&b| b == 0));
                p.write_bytes(0xab, size);
                let q = a.realloc(p, l, size * 2);
                assert!(std::slice::from_raw_parts(q, size).iter().all(|&b| b == 0xab));
                a.dealloc(q, Layout::from_size_align(size * 2, 64).unwrap());
            }
        }
    }
}
