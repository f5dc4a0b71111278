//! Helpers shared by the multi-process tests: the `bench` binary, unique instances and
//! output folders.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The `bench` executable built for these tests (it re-enters itself as plant,
/// controller and logger).
pub fn bench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bench"))
}

/// Runs `bench ARGS` and returns its output.
pub fn run(args: &[&str]) -> Output {
    bench().args(args).output().expect("spawn bench")
}

/// A unique instance name per test and process, so parallel tests never share memory.
pub fn instance(tag: &str) -> String {
    let n = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("t-{tag}-{}-{n}", std::process::id())
}

/// A fresh output folder under the target directory's tmp.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(instance(tag));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("out dir");
    d
}

/// Stdout and stderr as text, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
