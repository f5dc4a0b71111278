//! `bench core`: the controller's per-step core measured in process, against the
//! arithmetic it has to do.
//!
//! The keeper is the one the controller process runs (built by
//! [`controller::cli::build_arma`] from the same scenario, vessel and configuration), fed
//! by the plant's simulator in the same thread; the scenario is restarted (new plant, new
//! keeper) as often as needed to collect the requested number of steady-state steps.
//! Warm-up steps (window not yet full) are not counted.
//!
//! Per counted step it records the keeper's own stage times (train, predict, optimise:
//! read at the stage boundaries), the wall time of the whole `step` call (*core*), and the
//! heap allocations made inside it (a counting global allocator, [`CountingAlloc`], which
//! the `bench` binary installs: one thread-local increment per allocation).
//!
//! The *floor* is the step's arithmetic, counted analytically from the sizes
//! ([`flops_per_step`]), at this machine's measured scalar rate ([`scalar_rate`]: four
//! independent scalar multiply-add chains, no SIMD), plus its `tanh`/`atanh` evaluations
//! at the measured cost of a `tanh`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use controller::arma::ArmaConfig;
use controller::optimiser::Search;
use controller::station::{Decision, StationKeeper};
use hdrhistogram::Histogram;
use plant::simulator::clamp_to_vessel;
use serde::Serialize;
use shared::sample::Mode;
use shared::{Scenario, VesselConfig};

use crate::sim::{observe, scenario_simulator, RunError};

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}
static INSTALLED: AtomicBool = AtomicBool::new(false);

/// A global allocator that counts allocations (and reallocations) per thread, then
/// defers to the system allocator. Cost: one thread-local increment per allocation.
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
/// global allocator of this binary.
pub fn thread_allocations() -> Option<u64> {
    // Make sure at least one allocation went through the allocator before asking.
    drop(black_box(Box::new(0u8)));
    INSTALLED
        .load(Ordering::Relaxed)
        .then(|| ALLOCATIONS.with(Cell::get))
}

/// Percentiles of one stage (ns).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Stats {
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest.
    pub max: u64,
    /// Mean.
    pub mean: f64,
}

fn histogram() -> Histogram<u64> {
    // 1 ns .. 100 s, 3 significant digits: the bounds are constants, so this cannot fail.
    Histogram::new_with_bounds(1, 100_000_000_000, 3).unwrap_or_else(|_| unreachable!())
}

fn stats(h: &Histogram<u64>) -> Stats {
    Stats {
        p50: h.value_at_quantile(0.5),
        p90: h.value_at_quantile(0.9),
        p99: h.value_at_quantile(0.99),
        p999: h.value_at_quantile(0.999),
        max: h.max(),
        mean: h.mean(),
    }
}

/// The analytic arithmetic of one controller step, from the sizes.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FlopCount {
    /// Floating-point operations (a multiply-add counts 2), everything but `tanh`/`atanh`.
    pub flops: u64,
    /// Of which training.
    pub train: u64,
    /// Of which the predictor after training.
    pub predict: u64,
    /// Of which the optimiser.
    pub optimise: u64,
    /// `tanh` and `atanh` evaluations.
    pub transcendentals: u64,
}

/// Counts the step's arithmetic for configuration `cfg` at horizon 1 with the dual
/// ridge (the product's defaults; other configurations are counted the same way, which
/// undercounts Gauss–Newton and horizons > 1).
///
/// With `K` rows, window `W = K + max(m_u, m_y)`, `P = 2(m_u + 1) + 6 m_y + N_f` features
/// and 6 outputs, training is: scaling over the window (`8W` compare-subtracts, 2 each),
/// the design matrix (`K(P − N_f)` normalisations, 2 each; `K·N_f` nodes, 4 + a `tanh`),
/// targets (`6K`: increment 2, decomposition 4, scale 1, `atanh`, centre 2), centring the
/// columns (`2KP`), the Gram matrix (`K(K+1)/2` dots of length `P`), the Cholesky factor
/// (`K³/3`), six pairs of triangular solves (`2K²` each), the weights `Φcᵀα` (`6·2KP`),
/// the biases (`6·2P`) and the prediction cache (a row, and six dots of length
/// `P − 2 − N_f`). Predicting the free response is one row's nodes and six dots of length
/// `N_f + 2`; the optimiser's cost is `evaluations × (affine prediction 24 + Φ 20)`, plus
/// the quadratic model (`6 × 12`) for the exact search.
pub fn flops_per_step(cfg: &ArmaConfig, evaluations: f64) -> FlopCount {
    let p = &cfg.predictor;
    let (k, nf) = (p.k as u64, p.n_f as u64);
    let w = k + p.m_u.max(p.m_y) as u64;
    let np = (2 * (p.m_u + 1) + 6 * p.m_y + p.n_f) as u64;
    let train = 8 * w * 2
        + k * (np - nf) * 2
        + k * nf * 4
        + 6 * k * 9
        + 2 * k * np
        + k * (k + 1) / 2 * 2 * np
        + k * k * k / 3
        + 6 * 2 * k * k
        + 6 * 2 * k * np
        + 6 * 2 * np
        + (np - nf) * 2
        + nf * 4
        + 6 * 2 * (np - 2 - nf);
    let predict = 4 + nf * 4 + 6 * (2 * (nf + 2) + 2) + 6 * 4;
    let model = if cfg.search == Search::Exact { 72 } else { 0 };
    let optimise = (evaluations * 44.0).round() as u64 + model;
    FlopCount {
        flops: train + predict + optimise,
        train,
        predict,
        optimise,
        transcendentals: k * nf + 6 * k + nf + nf + 6,
    }
}

/// This machine's measured scalar arithmetic rates.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ScalarRate {
    /// A dot product of length 47 with one accumulator (each add waits for the previous
    /// one), as a plain `iter().zip().map().sum()` is written: Gflop/s.
    pub dot_gflops: f64,
    /// The same with four independent scalar accumulators (the scalar units' throughput,
    /// no SIMD): Gflop/s. The floor is taken at this rate.
    pub independent_gflops: f64,
    /// One `tanh` of independent arguments (throughput, ns).
    pub tanh_ns: f64,
    /// One `Instant::now()` (ns).
    pub clock_ns: f64,
}

fn best_of<F: FnMut() -> f64>(mut f: F) -> f64 {
    (0..5).map(|_| f()).fold(f64::INFINITY, f64::min)
}

/// Measures the scalar rates (best of five runs of each loop, ~10 ms in all). The inputs
/// pass through `black_box` by mutable reference each repetition, so nothing is hoisted.
pub fn scalar_rate() -> ScalarRate {
    const N: usize = 48;
    const REPS: usize = 20_000;
    let mut a: Vec<f64> = (0..N).map(|i| 1.0 + i as f64 * 1e-3).collect();
    let mut b: Vec<f64> = (0..N).map(|i| 0.5 - i as f64 * 1e-4).collect();
    let dot_s = best_of(|| {
        let t = Instant::now();
        let mut s = 0.0;
        for _ in 0..REPS {
            let (a, b) = (black_box(&mut a), black_box(&mut b));
            s += a.iter().zip(b.iter()).map(|(x, y)| x * y).sum::<f64>();
        }
        black_box(s);
        t.elapsed().as_secs_f64()
    });
    let ind_s = best_of(|| {
        let t = Instant::now();
        let mut acc = [0.0f64; 4];
        for _ in 0..REPS {
            let (a, b) = (black_box(&mut a), black_box(&mut b));
            for (ca, cb) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
                // Four independent chains; black_box keeps them scalar (no SIMD).
                for l in 0..4 {
                    acc[l] += black_box(ca[l]) * cb[l];
                }
            }
        }
        black_box(acc);
        t.elapsed().as_secs_f64()
    });
    let mut xs: Vec<f64> = (0..64).map(|i| -0.9 + i as f64 * 0.028).collect();
    let tanh_reps = REPS / 16;
    let tanh_s = best_of(|| {
        let t = Instant::now();
        let mut s = 0.0;
        for _ in 0..tanh_reps {
            let xs = black_box(&mut xs);
            for x in xs.iter() {
                s += x.tanh();
            }
        }
        black_box(s);
        t.elapsed().as_secs_f64()
    });
    let clock_s = best_of(|| {
        let t = Instant::now();
        for _ in 0..REPS {
            black_box(Instant::now());
        }
        t.elapsed().as_secs_f64()
    });
    let flops = (2 * N * REPS) as f64;
    ScalarRate {
        dot_gflops: flops / dot_s / 1e9,
        independent_gflops: flops / ind_s / 1e9,
        tanh_ns: tanh_s / (64 * tanh_reps) as f64 * 1e9,
        clock_ns: clock_s / REPS as f64 * 1e9,
    }
}

/// What `bench core` measured.
#[derive(Debug, Clone, Serialize)]
pub struct CoreReport {
    /// Counted (steady-state) steps.
    pub steps: u64,
    /// Training.
    pub train: Stats,
    /// The predictor after training.
    pub predict: Stats,
    /// The optimiser.
    pub optimise: Stats,
    /// The whole `step` call, timed around it.
    pub core: Stats,
    /// One step of the DP observer (`controller::observer::Observer::step`) on the same
    /// observations, timed on its own (ns): the cost the observer adds in front of the
    /// keeper in the controller process.
    pub observer: Stats,
    /// Heap allocations per observer step (`null` without the counting allocator).
    pub observer_allocations_per_step: Option<f64>,
    /// Heap allocations per counted step (`null` without the counting allocator).
    pub allocations_per_step: Option<f64>,
    /// Analytic floating-point operations per step (see [`flops_per_step`]).
    pub flops_per_step: u64,
    /// The same, split by stage.
    pub flops: FlopCount,
    /// Measured scalar rates.
    pub scalar: ScalarRate,
    /// Gflop/s the floor is taken at (`scalar.independent_gflops`).
    pub scalar_gflops: f64,
    /// `flops / scalar_gflops + transcendentals × tanh_ns` (ns).
    pub floor_ns: f64,
    /// `core.p50 / floor_ns`.
    pub ratio_p50_to_floor: f64,
    /// The keeper's own clock reads per step × their cost (ns): what the stage timing costs.
    pub instrumentation_ns_per_step: f64,
    /// Mean optimiser cost evaluations per counted step.
    pub mean_evaluations: f64,
    /// Scenario restarts needed.
    pub episodes: u64,
    /// The scenario.
    pub scenario: String,
    /// `/proc/loadavg`'s 1-minute load when the run ended (other work on the machine).
    pub loadavg_1m: Option<f64>,
}

/// Clock reads the ARMA keeper makes per optimising step (train | predict | optimise).
pub const KEEPER_CLOCK_READS: f64 = 4.0;

/// `/proc/loadavg`'s 1-minute load, if readable.
pub fn loadavg() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Runs `steps` steady-state steps of the ARMA keeper built from `cfg` on scenario `sc`.
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    cfg: &ArmaConfig,
    steps: u64,
) -> Result<CoreReport, RunError> {
    let units = vessel.units();
    let dt_s = units.time_to_si(sc.scenario.dt);
    let per_episode = sc.steps().max(1);
    let mut h = [histogram(), histogram(), histogram(), histogram()];
    let mut h_obs = histogram();
    let mut obs_allocs = 0u64;
    let mut counted = 0u64;
    let mut episodes = 0u64;
    let mut allocs = 0u64;
    let mut evaluations = 0u64;
    let counting = thread_allocations().is_some();
    while counted < steps {
        episodes += 1;
        let mut sim = scenario_simulator(sc, vessel)?;
        let mut keeper = controller::cli::build_arma(cfg.clone(), sc, vessel)?;
        let mut observer = controller::cli::observer_for(&cfg.observer, sc, vessel);
        let mut auto_steps = 0u64;
        for _ in 0..per_episode {
            if counted >= steps {
                break;
            }
            let obs = observe(units, &sim.state, sim.inputs, sim.t_s);
            let a0 = if counting { thread_allocations() } else { None };
            let t0 = Instant::now();
            let d: Decision = keeper.step(black_box(&obs));
            let core = t0.elapsed().as_nanos() as u64;
            let a1 = if counting { thread_allocations() } else { None };
            let t_obs = Instant::now();
            black_box(observer.step(black_box(&obs)));
            let obs_ns = t_obs.elapsed().as_nanos() as u64;
            let a2 = if counting { thread_allocations() } else { None };
            if d.mode == Mode::Auto {
                auto_steps += 1;
                // The first optimising steps of an episode are warm-up (first training).
                if auto_steps > 2 {
                    counted += 1;
                    evaluations += u64::from(d.evaluations);
                    for (hist, v) in
                        h.iter_mut()
                            .zip([d.train_ns, d.predict_ns, d.optimise_ns, core])
                    {
                        hist.saturating_record(v.max(1));
                    }
                    h_obs.saturating_record(obs_ns.max(1));
                    if let (Some(a0), Some(a1), Some(a2)) = (a0, a1, a2) {
                        // `thread_allocations` itself allocates once (its probe box).
                        allocs += a1.saturating_sub(a0).saturating_sub(1);
                        obs_allocs += a2.saturating_sub(a1).saturating_sub(1);
                    }
                }
            }
            sim.step(clamp_to_vessel(vessel, d.u), dt_s)?;
        }
    }
    let scalar = scalar_rate();
    let mean_evaluations = evaluations as f64 / counted.max(1) as f64;
    let flops = flops_per_step(cfg, mean_evaluations);
    let floor_ns =
        flops.flops as f64 / scalar.dot_gflops + flops.transcendentals as f64 * scalar.tanh_ns;
    let core = stats(&h[3]);
    Ok(CoreReport {
        steps: counted,
        train: stats(&h[0]),
        predict: stats(&h[1]),
        optimise: stats(&h[2]),
        core,
        observer: stats(&h_obs),
        observer_allocations_per_step: counting.then(|| obs_allocs as f64 / counted.max(1) as f64),
        allocations_per_step: counting.then(|| allocs as f64 / counted.max(1) as f64),
        flops_per_step: flops.flops,
        flops,
        scalar,
        scalar_gflops: scalar.independent_gflops,
        floor_ns,
        ratio_p50_to_floor: core.p50 as f64 / floor_ns,
        instrumentation_ns_per_step: KEEPER_CLOCK_READS * scalar.clock_ns,
        mean_evaluations,
        episodes,
        scenario: sc.scenario.name.clone(),
        loadavg_1m: loadavg(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a flop count that does not follow the sizes (e.g. a term dropped or
    /// hard-coded): the Gram matrix term alone must grow as K² and the total with P.
    #[test]
    fn flop_count_follows_the_sizes() {
        let base = ArmaConfig::default();
        let f = flops_per_step(&base, 2.0);
        assert_eq!(f.flops, f.train + f.predict + f.optimise);
        // Defaults: K = 15, P = 47: the Gram matrix alone is 120 · 94 = 11 280 flops.
        assert!(f.train > 11_280 && f.train < 40_000, "{f:?}");
        let mut big = base.clone();
        big.predictor.k = 30;
        let g = flops_per_step(&big, 2.0);
        assert!(g.train as f64 > 2.5 * f.train as f64, "{f:?} {g:?}");
        let mut wide = base;
        wide.predictor.n_f = 15;
        let w = flops_per_step(&wide, 2.0);
        assert!(w.train > f.train && w.transcendentals > f.transcendentals);
    }

    /// Catches a core benchmark that counts warm-up steps, skips the optimiser or loses
    /// the stage times: a short run on the built-in scenario counts exactly the requested
    /// steps, restarts the scenario to get them, and every stage has a time.
    #[test]
    fn short_run_counts_steady_state_steps() {
        let sc = Scenario::builtin("dp-calm").expect("built-in");
        let v = VesselConfig::mariner();
        let n = sc.steps() + 100;
        let r = run(&sc, &v, &ArmaConfig::default(), n).expect("runs");
        assert_eq!(r.steps, n);
        assert_eq!(r.episodes, 2);
        assert!(r.train.p50 > 0 && r.predict.p50 > 0 && r.optimise.p50 > 0);
        assert!(r.core.p50 >= r.train.p50);
        assert!(
            r.mean_evaluations >= 1.0 && r.mean_evaluations <= 2.0,
            "{r:?}"
        );
        assert!(r.scalar.dot_gflops > 0.0 && r.floor_ns > 0.0);
    }
}
