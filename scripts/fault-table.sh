#!/usr/bin/env bash
# Measures the single-failure table of docs/faults.md and prints it as Markdown.
#
# Runs, one test at a time (so that the figures are not disturbed by each other), the
# probe tests of tests/faults.rs (SIGKILL, SIGTERM and a 3 s SIGSTOP of the plant,
# the controller and the logger at 200 Hz and 1 kHz under `bench run
# --restart-on-crash`), the single-failure tests of tests/containment.rs (full disk
# under the consoles and under the run log, one flipped byte in the log, a busy instance, a read-only output
# folder) and, if tests/bridge.rs has it, the silent-NMEA-input test. Each of those
# tests prints its row as `ROW | … |`; this script collects them. A failing test still
# prints the rows measured so far and the script exits non-zero.
#
# Usage: scripts/fault-table.sh [extra cargo test arguments, e.g. --release]
# The full log is kept in target/fault-table.log.
set -uo pipefail
cd "$(dirname "$0")/.."
log=target/fault-table.log
mkdir -p target
filters=()
for role in controller logger plant; do
    for act in killed terminated hung; do
        [ "$role" = plant ] && [ "$act" = hung ] && act=stalled
        filters+=("${act}_${role}_200_hz" "${act}_${role}_1_khz")
    done
done
filters+=(
    a_full_disk_under_stdout_and_stderr_stops_no_control_process
    a_full_disk_under_the_run_log_costs_the_record_never_the_control
    a_read_only_out_folder_is_refused_before_any_child_starts
    one_changed_byte_in_a_recorded_log_is_one_bad_record
    a_run_on_a_busy_instance_is_refused_before_any_child_starts
    silent_input_for_5_s_brings_the_safe_orders_after_the_hold_limit_and_the_alarm
)
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
cargo test -p bench "$@" --test faults --test containment --test bridge -- \
    --nocapture --test-threads=1 --exact "${filters[@]}" >"$log" 2>&1
status=$?
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg); cargo test exit $status; log $log" >&2
echo "| failure | detected after | recovered after | max excursion (at the fault) | exit | test | load |"
echo "|---|---|---|---|---|---|---|"
grep -ao 'ROW |.*' "$log" | sed 's/^ROW //'
# The bridge's silent input prints its reference_lost episode (tests/bridge.rs).
grep -ao 'reference_lost: .*; orders held .*' "$log" | sed -E \
    's/.*orders held ([0-9.]+) s.*/| silent NMEA input 5 s, bridge at 50 Hz | `reference_lost` after \1 s (hold limit 2 s): safe orders | at the first fix again (1 episode) | — (no plant: orders checked on the wire) | 0 | `silent_input_for_5_s_brings_the_safe_orders_after_the_hold_limit_and_the_alarm` | |/'
grep -a -E '^test result|FAILED|panicked' "$log" >&2
exit $status
