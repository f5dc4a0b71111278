//! Console output that never fails the process.
//!
//! `println!` and `eprintln!` panic ("failed printing to stdout") when the write fails:
//! a child whose stdout or stderr is a file on a full disk, a closed descriptor, or
//! `/dev/full`. A control process (plant, controller, sensor bridge, logger) must never
//! stop steering or recording because its console cannot be written, so every print of
//! those processes goes through this module: the text is written once, and a failed
//! write is counted ([`failed_writes`]) and otherwise ignored. Nothing here retries or
//! blocks beyond the single `write` the standard streams do.
//!
//! Use the macros: [`outln!`](crate::outln) (stdout, with a newline),
//! [`errln!`](crate::errln) (stderr, with a newline) and [`err!`](crate::err) (stderr,
//! no newline: a progress line).

use std::fmt;
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};

static FAILED: AtomicU64 = AtomicU64::new(0);

/// The standard stream a console write goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Standard output.
    Out,
    /// Standard error.
    Err,
}

/// Writes `args` (plus a newline when `newline`) to `stream` and flushes it; returns
/// whether it was written. A failed write or flush is counted in [`failed_writes`] and
/// never panics.
pub fn write(stream: Stream, args: fmt::Arguments<'_>, newline: bool) -> bool {
    let r = match stream {
        Stream::Out => write_to(&mut std::io::stdout().lock(), args, newline),
        Stream::Err => write_to(&mut std::io::stderr().lock(), args, newline),
    };
    if r.is_err() {
        FAILED.fetch_add(1, Ordering::Relaxed);
    }
    r.is_ok()
}

/// Writes `args` (and a newline) to `w` and flushes it.
fn write_to(w: &mut impl Write, args: fmt::Arguments<'_>, newline: bool) -> std::io::Result<()> {
    w.write_fmt(args)?;
    if newline {
        w.write_all(b"\n")?;
    }
    w.flush()
}

/// Console writes of this process that failed so far (both streams).
pub fn failed_writes() -> u64 {
    FAILED.load(Ordering::Relaxed)
}

/// Like `println!`, but a failed write is counted, never a panic
/// ([`console`](crate::console)).
#[macro_export]
macro_rules! outln {
    () => {
        $crate::console::write($crate::console::Stream::Out, format_args!(""), true)
    };
    ($($arg:tt)*) => {
        $crate::console::write($crate::console::Stream::Out, format_args!($($arg)*), true)
    };
}

/// Like `eprintln!`, but a failed write is counted, never a panic
/// ([`console`](crate::console)).
#[macro_export]
macro_rules! errln {
    () => {
        $crate::console::write($crate::console::Stream::Err, format_args!(""), true)
    };
    ($($arg:tt)*) => {
        $crate::console::write($crate::console::Stream::Err, format_args!($($arg)*), true)
    };
}

/// Like `eprint!` (no newline), but a failed write is counted, never a panic
/// ([`console`](crate::console)).
#[macro_export]
macro_rules! err {
    ($($arg:tt)*) => {
        $crate::console::write($crate::console::Stream::Err, format_args!($($arg)*), false)
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writer that always fails, as `/dev/full` does.
    struct Full;
    impl Write for Full {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::Error::from_raw_os_error(libc::ENOSPC))
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A failing stream gives an error to count instead of a panic, and a working one
    /// gets the text and the newline. Catches a writer that swallows the error without
    /// reporting it (the count would stay 0) or drops the newline.
    #[test]
    fn a_failed_write_is_an_error_not_a_panic() {
        assert!(write_to(&mut Full, format_args!("x {}", 1), true).is_err());
        let mut v = Vec::new();
        assert!(write_to(&mut v, format_args!("x {}", 1), true).is_ok());
        assert_eq!(v, b"x 1\n");
    }
}
