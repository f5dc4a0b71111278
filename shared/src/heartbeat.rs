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

/// One mapping of a heartbeat block: its beat counter and flags, accessed only
/// atomically. The one place that maps a block, for both ends: the child's
/// ([`install`], mapped for the life of the process) and the supervisor's
/// ([`Block::create`], unmapped when dropped).
pub struct Mapping {
    base: std::ptr::NonNull<u8>,
}

// SAFETY: the mapping is shared memory accessed only through atomics; the pointer is
// owned by this value and valid until it is dropped.
unsafe impl Send for Mapping {}
// SAFETY: as above: `&Mapping` only hands out `&AtomicU64`.
unsafe impl Sync for Mapping {}

impl Mapping {
    /// Maps [`BLOCK_LEN`] bytes of `fd` (not taken over: the caller keeps closing it).
    /// Only a descriptor at least [`BLOCK_LEN`] long: a shorter file (a wrong or stale
    /// `DP_HEARTBEAT_FD`) would fault on the first beat (SIGBUS past its end).
    pub fn of_fd(fd: i32) -> std::io::Result<Self> {
        // SAFETY: fstat writes into the zeroed struct it is given.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        if unsafe { libc::fstat(fd, &mut st) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if (st.st_size as u64) < BLOCK_LEN as u64 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "heartbeat descriptor {fd}: {} bytes, the block needs {BLOCK_LEN}",
                    st.st_size
                ),
            ));
        }
        // SAFETY: maps BLOCK_LEN bytes of a descriptor at least that long; the result
        // is checked.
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
            return Err(std::io::Error::last_os_error());
        }
        std::ptr::NonNull::new(p.cast::<u8>())
            .map(|base| Self { base })
            .ok_or_else(|| std::io::Error::other("mmap returned null"))
    }

    fn at(&self, offset: usize) -> &AtomicU64 {
        // SAFETY: the mapping is page-aligned and BLOCK_LEN long, so both offsets are
        // 8-byte aligned and in bounds; AtomicU64 has u64's layout, and the block is
        // only ever accessed atomically (by the child and the supervisor); it lives as
        // long as `self`.
        unsafe { &*(self.base.as_ptr().add(offset) as *const AtomicU64) }
    }

    /// The beat counter.
    pub fn beats(&self) -> &AtomicU64 {
        self.at(BEATS_OFFSET)
    }

    /// The flags ([`FINAL_PUBLISHED`], [`STEPS_COMPLETE`]).
    pub fn flags(&self) -> &AtomicU64 {
        self.at(FLAGS_OFFSET)
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: unmaps what `of_fd` mapped, once.
        unsafe {
            libc::munmap(self.base.as_ptr().cast(), BLOCK_LEN);
        }
    }
}

/// The supervisor's end of a fresh heartbeat block: an anonymous `memfd` of
/// [`BLOCK_LEN`] bytes (counter and flags 0) and its mapping.
pub struct Block {
    // Field order: unmapped before the descriptor is closed.
    map: Mapping,
    fd: std::os::fd::OwnedFd,
}

impl Block {
    /// A new block.
    pub fn create() -> std::io::Result<Self> {
        use std::os::fd::{AsRawFd, FromRawFd};
        // SAFETY: memfd_create with a NUL-terminated name; the result is checked.
        let raw = unsafe { libc::memfd_create(c"dp-heartbeat".as_ptr(), libc::MFD_CLOEXEC) };
        if raw < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `raw` is a descriptor just created and owned by nothing else.
        let fd = unsafe { std::os::fd::OwnedFd::from_raw_fd(raw) };
        // SAFETY: ftruncate on our memfd; the result is checked.
        if unsafe { libc::ftruncate(fd.as_raw_fd(), BLOCK_LEN as libc::off_t) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let map = Mapping::of_fd(fd.as_raw_fd())?;
        Ok(Self { map, fd })
    }

    /// The descriptor to pass to the child (close-on-exec in this process).
    pub fn fd(&self) -> i32 {
        use std::os::fd::AsRawFd;
        self.fd.as_raw_fd()
    }

    /// The block's mapping.
    pub fn mapping(&self) -> &Mapping {
        &self.map
    }
}

static BLOCK: OnceLock<Option<Mapping>> = OnceLock::new();

/// Maps the supervisor's heartbeat block, if [`ENV`] names one (once; later calls do
/// nothing). Call it at start-up, before the loop: the first call reads the environment.
pub fn install() {
    BLOCK.get_or_init(|| {
        let fd: i32 = std::env::var(ENV).ok()?.trim().parse().ok()?;
        Mapping::of_fd(fd).ok()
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
        b.beats().fetch_add(1, Ordering::Relaxed);
    }
}

/// Sets `flag` ([`FINAL_PUBLISHED`], [`STEPS_COMPLETE`]).
#[inline]
pub fn set_flag(flag: u64) {
    if let Some(Some(b)) = BLOCK.get() {
        b.flags().fetch_or(flag, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a heartbeat mapped over a descriptor shorter than the block (a wrong
    /// `DP_HEARTBEAT_FD`): the first beat would then die of SIGBUS; it must be refused.
    #[test]
    fn a_descriptor_shorter_than_the_block_is_not_mapped() {
        // SAFETY: an anonymous memfd, left at 0 bytes, then 8, closed at the end.
        let fd = unsafe { libc::memfd_create(c"hb-short".as_ptr(), libc::MFD_CLOEXEC) };
        assert!(fd >= 0);
        assert!(Mapping::of_fd(fd).is_err());
        // SAFETY: fd is a valid memfd.
        assert_eq!(unsafe { libc::ftruncate(fd, 8) }, 0);
        let e = Mapping::of_fd(fd)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("8 bytes"), "{e}");
        assert!(Mapping::of_fd(-1).is_err());
        // SAFETY: closes the memfd made above.
        unsafe { libc::close(fd) };
    }

    /// Catches a block layout the two ends would misread: beats and flags written
    /// through a second mapping of a created block (as the child maps it) land at their
    /// documented offsets of the shared memory and are read by the supervisor's end.
    #[test]
    fn beats_and_flags_land_at_their_offsets_and_are_seen_by_both_ends() {
        let block = Block::create().expect("memfd");
        let child = Mapping::of_fd(block.fd()).expect("map");
        child.beats().fetch_add(3, Ordering::Relaxed);
        child.flags().fetch_or(FINAL_PUBLISHED, Ordering::Release);
        let mut buf = [0u8; BLOCK_LEN];
        // SAFETY: reads BLOCK_LEN bytes into a buffer of that size.
        let n = unsafe { libc::pread(block.fd(), buf.as_mut_ptr().cast(), BLOCK_LEN, 0) };
        assert_eq!(n, BLOCK_LEN as isize);
        let at = |o: usize| u64::from_ne_bytes(buf[o..o + 8].try_into().unwrap());
        assert_eq!(at(BEATS_OFFSET), 3);
        assert_eq!(at(FLAGS_OFFSET), FINAL_PUBLISHED);
        assert_eq!(block.mapping().beats().load(Ordering::Relaxed), 3);
        assert_eq!(
            block.mapping().flags().load(Ordering::Acquire),
            FINAL_PUBLISHED
        );
    }
}
