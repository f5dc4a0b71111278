//! The heartbeat a supervised process shows its supervisor: a counter it advances on
//! every turn of its loop (the plant once per tick, the controller on every state and
//! every idle wake-up, the logger on every poll) and flags for how the run stands, in a
//! small shared-memory block the supervisor created (a `memfd`, no file on any disk).
//!
//! The supervisor passes the block's file descriptor in the environment variable
//! [`ENV`]; [`install`] maps it once at start-up, and [`beat`] / [`set_flag`] are then
//! one relaxed atomic operation each: no allocation, no lock, no system call, fit for
//! the per-tick path. Without the variable (a process started by hand, a unit test)
//! every call is a no-op.
//!
//! A process that stops advancing its counter (SIGSTOP, a deadlock, an endless loop) is
//! the supervisor's to judge: see `bench run --hang-timeout-ms`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// The environment variable holding the heartbeat block's file descriptor.
pub const ENV: &str = "DP_HEARTBEAT_FD";
/// The block's size in bytes.
pub const BLOCK_LEN: usize = 64;
/// Byte offset of the beat counter (`u64`).
pub const BEATS_OFFSET: usize = 0;
/// Byte offset of the flags (`u64`).
pub const FLAGS_OFFSET: usize = 8;

/// Flag: the plant (or sensor bridge) has published its final state.
pub const FINAL_PUBLISHED: u64 = 1;
/// Flag: the plant ran every tick it was asked to (set just before the final state).
pub const STEPS_COMPLETE: u64 = 2;

struct Block {
    beats: &'static AtomicU64,
    flags: &'static AtomicU64,
}

static BLOCK: OnceLock<Option<Block>> = OnceLock::new();

fn map(fd: i32) -> Option<Block> {
    // Only a descriptor at least BLOCK_LEN long: a shorter file (a wrong or stale
    // `DP_HEARTBEAT_FD`) would fault on the first beat (SIGBUS past its end).
    // SAFETY: fstat writes into the zeroed struct it is given.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(fd, &mut st) } != 0 || (st.st_size as u64) < BLOCK_LEN as u64 {
        return None;
    }
    // SAFETY: maps BLOCK_LEN bytes of a descriptor the supervisor handed over; the
    // result is checked, and the mapping is never unmapped (it lives as the process).
    let p = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            BLOCK_LEN,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED,
            fd,
            0,
        )
    };
    if p == libc::MAP_FAILED {
        return None;
    }
    let base = p as *const u8;
    // SAFETY: the mapping is page-aligned and BLOCK_LEN long, so both offsets are
    // 8-byte aligned and in bounds; AtomicU64 has u64's layout, and the block is only
    // ever accessed atomically (here and by the supervisor).
    unsafe {
        Some(Block {
            beats: &*(base.add(BEATS_OFFSET) as *const AtomicU64),
            flags: &*(base.add(FLAGS_OFFSET) as *const AtomicU64),
        })
    }
}

/// Maps the supervisor's heartbeat block, if [`ENV`] names one (once; later calls do
/// nothing). Call it at start-up, before the loop: the first call reads the environment.
pub fn install() {
    BLOCK.get_or_init(|| {
        let fd: i32 = std::env::var(ENV).ok()?.trim().parse().ok()?;
        map(fd)
    });
}

/// Whether a heartbeat block is mapped (a supervised process).
pub fn installed() -> bool {
    matches!(BLOCK.get(), Some(Some(_)))
}

/// One sign of progress.
#[inline]
pub fn beat() {
    if let Some(Some(b)) = BLOCK.get() {
        b.beats.fetch_add(1, Ordering::Relaxed);
    }
}

/// Sets `flag` ([`FINAL_PUBLISHED`], [`STEPS_COMPLETE`]).
#[inline]
pub fn set_flag(flag: u64) {
    if let Some(Some(b)) = BLOCK.get() {
        b.flags.fetch_or(flag, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a block layout the supervisor would misread: beats and flags written
    /// through a mapping land at their documented offsets of the shared memory.
    /// Catches a heartbeat mapped over a descriptor shorter than the block (a wrong
    /// `DP_HEARTBEAT_FD`): the first beat would then die of SIGBUS; it must be refused.
    #[test]
    fn a_descriptor_shorter_than_the_block_is_not_mapped() {
        // SAFETY: an anonymous memfd, left at 0 bytes, then 8, closed at the end.
        let fd = unsafe { libc::memfd_create(c"hb-short".as_ptr(), libc::MFD_CLOEXEC) };
        assert!(fd >= 0);
        assert!(map(fd).is_none());
        // SAFETY: fd is a valid memfd.
        assert_eq!(unsafe { libc::ftruncate(fd, 8) }, 0);
        assert!(map(fd).is_none());
        assert!(map(-1).is_none());
        // SAFETY: closes the memfd made above.
        unsafe { libc::close(fd) };
    }

    #[test]
    fn beats_and_flags_land_at_their_offsets() {
        // SAFETY: an anonymous memfd of BLOCK_LEN bytes, closed at the end.
        let fd = unsafe { libc::memfd_create(c"hb-test".as_ptr(), libc::MFD_CLOEXEC) };
        assert!(fd >= 0);
        // SAFETY: fd is a valid memfd.
        assert_eq!(unsafe { libc::ftruncate(fd, BLOCK_LEN as libc::off_t) }, 0);
        let b = map(fd).expect("map");
        b.beats.fetch_add(3, Ordering::Relaxed);
        b.flags.fetch_or(FINAL_PUBLISHED, Ordering::Release);
        let mut buf = [0u8; BLOCK_LEN];
        // SAFETY: reads BLOCK_LEN bytes into a buffer of that size.
        let n = unsafe { libc::pread(fd, buf.as_mut_ptr().cast(), BLOCK_LEN, 0) };
        assert_eq!(n, BLOCK_LEN as isize);
        let at = |o: usize| u64::from_ne_bytes(buf[o..o + 8].try_into().unwrap());
        assert_eq!(at(BEATS_OFFSET), 3);
        assert_eq!(at(FLAGS_OFFSET), FINAL_PUBLISHED);
        // SAFETY: closing the test's own descriptor.
        unsafe { libc::close(fd) };
    }
}
