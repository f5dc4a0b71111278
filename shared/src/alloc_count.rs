//! A counting global allocator: allocations (and reallocations) per thread, then the
//! system allocator. The proof that a per-tick path allocates nothing: a binary or test
//! installs it (`#[global_allocator] static A: CountingAlloc = CountingAlloc;`) and
//! compares [`thread_allocations`] around the code. Cost: one thread-local increment per
//! allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::sync::atomic::{AtomicBool, Ordering};

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}
static INSTALLED: AtomicBool = AtomicBool::new(false);

/// The counting allocator (see the module docs).
pub struct CountingAlloc;

#[inline]
fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
    if !INSTALLED.load(Ordering::Relaxed) {
        INSTALLED.store(true, Ordering::Relaxed);
    }
}

// SAFETY: every method defers to `System` with the same arguments.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations made so far on this thread, or `None` if [`CountingAlloc`] is not the
/// global allocator of this binary. The call itself allocates once (a probe, so that at
/// least one allocation went through the allocator before asking): subtract 1 from the
/// difference of two calls.
pub fn thread_allocations() -> Option<u64> {
    drop(black_box(Box::new(0u8)));
    INSTALLED
        .load(Ordering::Relaxed)
        .then(|| ALLOCATIONS.with(Cell::get))
}
