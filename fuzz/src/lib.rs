//! What every fuzz target links: an allocator that turns one allocation over
//! [`ALLOCATION_LIMIT_BYTES`] into a crash, so that an input driving an unbounded
//! allocation is caught whether or not a sanitizer is built in (libFuzzer's own
//! `-malloc_limit_mb` needs one; `scripts/fuzz.sh` builds without by default).
//! Each target says `use bodyshape_fuzz as _;` to link it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;

/// The largest single allocation an input may cause: 2 GiB, as `-malloc_limit_mb=2048`.
pub const ALLOCATION_LIMIT_BYTES: usize = 2 << 30;

/// The system allocator, aborting (a crash libFuzzer records, with its input) on a
/// request over [`ALLOCATION_LIMIT_BYTES`].
pub struct LimitedAllocator;

fn refuse(size: usize) -> ! {
    // No allocation here: a fixed message, then the size's digits from a stack buffer.
    let mut digits = [0u8; 20];
    let (mut n, mut at) = (size, digits.len());
    loop {
        at -= 1;
        digits[at] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    let mut err = std::io::stderr();
    let _ = err.write_all(b"==fuzz== one allocation of ");
    let _ = err.write_all(&digits[at..]);
    let _ = err.write_all(b" bytes, over the 2 GiB limit\n");
    std::process::abort();
}

// SAFETY: every call is passed on to the system allocator unchanged, or aborts.
unsafe impl GlobalAlloc for LimitedAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT_BYTES {
            refuse(layout.size());
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT_BYTES {
            refuse(layout.size());
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's pointer and layout, from this allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > ALLOCATION_LIMIT_BYTES {
            refuse(new_size);
        }
        // SAFETY: the caller's pointer, layout and size, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: LimitedAllocator = LimitedAllocator;
