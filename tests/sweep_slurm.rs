//! A sweep as a 4-task Slurm job array on a single-node cluster brought up by
//! `scripts/slurm/cluster.sh`, merged by the array's dependent merge job: the merged table
//! must equal the unsharded run's. Needs root and Debian's `slurm-wlm` and `munge`
//! (the script installs them with apt-get when missing); when Slurm cannot be installed
//! or started the test fails with the script's message — it never skips.

mod common;

use common::{bench, out_dir, text};
use std::path::PathBuf;
use std::process::Command;

fn script(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scripts/slurm")
        .join(name)
}

/// Takes the cluster down when the test ends, passed or not.
struct Cluster;

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(script("cluster.sh")).arg("down").status();
    }
}

/// Catches a shard partition that depends on where a task runs, an array index read
/// wrongly from Slurm's environment (`--shard auto`), batch files that lose a shard or
/// do not merge, and a merge that differs from the unsharded table.
#[test]
fn slurm_array_of_4_shards_merges_to_the_unsharded_table() {
    let up = Command::new(script("cluster.sh"))
        .arg("up")
        .output()
        .unwrap();
    assert!(
        up.status.success(),
        "Slurm single-node cluster could not be brought up (scripts/slurm/cluster.sh up):\n{}",
        text(&up)
    );
    let _down = Cluster;
    let dir = out_dir("sweep-slurm");
    let grid = [
        "--currents",
        "0.9,1.0",
        "--directions",
        "0,15,-15",
        "--seeds",
        "2",
        "--disturbance",
        "--controllers",
        "arma,pid",
        "--duration",
        "4",
    ];
    let serial = dir.join("serial.csv");
    let o = bench()
        .arg("sweep")
        .args(grid)
        .args(["--quiet", "--threads", "1", "--csv"])
        .arg(&serial)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = dir.join("slurm");
    let o = Command::new(script("submit.sh"))
        .args(["--wait", "4"])
        .arg(&out)
        .args(grid)
        .env("BENCH", env!("CARGO_BIN_EXE_bench"))
        .output()
        .unwrap();
    let logs: String = ["shard-0.log", "shard-3.log", "merge.log"]
        .iter()
        .map(|f| {
            let t = std::fs::read_to_string(out.join(f)).unwrap_or_default();
            format!("{f}:\n{t}\n")
        })
        .collect();
    assert!(o.status.success(), "{}\n{logs}", text(&o));
    for k in 0..4 {
        let rows = std::fs::read_to_string(out.join(format!("shard-{k}.rows"))).unwrap();
        assert!(
            rows.starts_with(&format!("# bench-sweep-rows v2 shard={}/4 ", k + 1)),
            "{rows}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.csv")).unwrap(),
        std::fs::read_to_string(&serial).unwrap(),
        "{logs}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
