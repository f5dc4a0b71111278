//! Proves that the simulated plant's per-tick source allocates nothing, with the
//! scenario's instruments and the truth recording on: a counting global allocator
//! records allocations made on this test's thread while `state` + `apply` run.

use plant::source::{SimSource, StateSource};
use shared::alloc_count::{thread_allocations, CountingAlloc};
use shared::{Scenario, VesselConfig};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Catches an allocation per tick in the plant's source — the instruments' readings,
/// the per-quantity contract, or the truth recording (reserved up front; a `Vec` that
/// grew would allocate) — and a source whose states are not the instruments' (the
/// GNSS + gyro scenario reports no rate of turn).
#[test]
fn the_sim_source_with_instruments_and_truth_allocates_nothing_per_tick() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/dp-disturbed-gnss-gyro.toml"
    );
    let sc = Scenario::load(std::path::Path::new(path)).expect("scenario");
    let vessel = VesselConfig::mariner();
    let mut src = SimSource::measured_for_scenario(&sc, &vessel)
        .expect("source")
        .record_truth(2000);
    assert!(src.measured());
    // The exact source (the NMEA vessel's, which encodes its own readings) is not.
    assert!(!SimSource::for_scenario(&sc, &vessel)
        .expect("source")
        .measured());
    // Warm-up outside the count (first readings).
    for k in 0..10 {
        src.state(k, 0).expect("state");
        src.apply([0.05, 0.0]).expect("apply");
    }
    let before = thread_allocations().expect("the counting allocator is installed");
    let mut r_sum = 0.0;
    for k in 10..1500 {
        let s = src.state(k, 0).expect("state");
        r_sum += s.r.abs();
        src.apply([0.05 * ((k as f64) * 0.01).sin(), 0.0])
            .expect("apply");
    }
    let after = thread_allocations().expect("the counting allocator is installed");
    // The second call's own probe is the one allocation between them.
    assert_eq!(after - before - 1, 0, "allocations per tick");
    assert_eq!(src.truth().len(), 1500);
    assert!(
        src.truth().iter().any(|t| t.state.r != 0.0),
        "no yaw in the truth"
    );
    assert_eq!(
        r_sum, 0.0,
        "a rate of turn was published without a ROT sensor"
    );
}
