//! `bench core`: the controller's per-tick path measured in process, against the
//! arithmetic it has to do.
//!
//! Exactly what the controller process runs for each state: [`ControllerTick::on_state`]
//! (validation, the DP observer, the ARMA keeper built by [`controller::cli::build_arma`]
//! with the scenario's cost weights — `CostWeights::for_scenario`, as `controller run`
//! without `--config` — and wrapped by [`controller::cli::observed`]), fed by the plant's
//! simulator in the same thread through the same `StateSample`. The scenario is restarted
//! (new plant, new keeper) as often as needed to collect the requested number of
//! steady-state steps. Warm-up steps (window not yet full, first trainings) are not counted.
//!
//! Per counted step it records the keeper's own stage times (train, predict, optimise:
//! read at the stage boundaries), the body's wall time from the core's start to its end
//! (`TimingSample::core_ns`, what a HIL run reports as *core*), and the heap
//! allocations made inside `on_state` (a counting global allocator, [`CountingAlloc`],
//! which the `bench` binary installs: one thread-local increment per allocation).
//!
//! The *floor* is the step's arithmetic, counted analytically from the sizes
//! ([`flops_per_step`], a `tanh` counted at its approximation's 53 flops, an `atanh` at 40), at this
//! CPU's measured **peak** FMA rate ([`peak_rate`]: ten independent 4-lane fused
//! multiply-add chains, AVX2; the scalar rate where the CPU has no AVX2/FMA).

use std::cell::Cell;
use std::hint::black_box;
use std::time::Instant;

use controller::arma::ArmaConfig;
use controller::optimiser::Search;
use controller::tick::ControllerTick;
use controller::validate::Limits;
use hdrhistogram::Histogram;
use plant::simulator::clamp_to_vessel;
use serde::Serialize;
use shared::clock::monotonic_ns;
use shared::sample::{state_flags, Mode};
use shared::{Scenario, VesselConfig};

use crate::sim::{scenario_simulator, state_sample, RunError};

pub use shared::alloc_count::{thread_allocations, CountingAlloc};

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
    /// Of which the DP observer.
    pub observe: u64,
    /// Of which training.
    pub train: u64,
    /// Of which the predictor after training.
    pub predict: u64,
    /// Of which the optimiser.
    pub optimise: u64,
    /// `tanh` evaluations.
    pub tanh: u64,
    /// `atanh` evaluations.
    pub atanh: u64,
}

impl FlopCount {
    /// Everything, the transcendentals at [`TANH_FLOPS`] and [`ATANH_FLOPS`] each.
    pub fn total(&self) -> u64 {
        self.flops + self.tanh * TANH_FLOPS + self.atanh * ATANH_FLOPS
    }
}

/// Counts the step's arithmetic for configuration `cfg` at horizon 1 with the dual
/// ridge (the product's defaults; other configurations are counted the same way, which
/// undercounts Gauss–Newton and horizons > 1).
///
/// With `K` rows, window `W = K + max(m_u, m_y)`, `P = 2(m_u + 1) + 6 m_y + N_f` features
/// and 6 outputs:
///
/// * the observer (9 states): `F P Fᵀ` on the sparse Jacobian, rows then columns
///   (`2·9·18`: two rows of four couplings and one of one, 2 flops each; the yaw
///   model's one more coupling without a rate-of-turn sensor is not counted), plus the
///   process noise (9) and the kinematics (40), six scalar updates (gain 9, state 18,
///   `P −= k·row` `2·9²`) and symmetrising once (`2·9²`);
/// * training: scaling over the window (`8W` compare-subtracts, 2 each), the design matrix
///   (`K(P − N_f)` normalisations, 2 each; `K·N_f` nodes, 4 + a `tanh`), targets (`6K`:
///   increment 2, decomposition 4, scale 1, `atanh`, centre 2), centring the columns
///   (`2KP`), the Gram matrix (`K(K+1)/2` dots of length `P`), the Cholesky factor
///   (`K³/3`), six pairs of triangular solves (`2K²` each) — the dual form: no weights
///   are formed — and the prediction cache (a row, its centring `P`, `K` dots of length
///   `P`, the six intercepts `2K` and the candidate columns' weights `6·2K(2 + N_f)`);
/// * predicting the free response: one row's nodes and six dots of length `N_f + 2`;
/// * the optimiser: `evaluations × (affine prediction 24 + Φ 20)`, plus the quadratic
///   model (`6 × 12`) for the exact search.
pub fn flops_per_step(cfg: &ArmaConfig, evaluations: f64) -> FlopCount {
    let p = &cfg.predictor;
    let (k, nf) = (p.k as u64, p.n_f as u64);
    let w = k + p.m_u.max(p.m_y) as u64;
    let np = (2 * (p.m_u + 1) + 6 * p.m_y + p.n_f) as u64;
    let observe = 2 * 9 * 18 + 9 + 40 + 6 * (9 + 18 + 2 * 81) + 2 * 81;
    let train = 8 * w * 2
        + k * (np - nf) * 2
        + k * nf * 4
        + 6 * k * 9
        + 2 * k * np
        + k * (k + 1) / 2 * 2 * np
        + k * k * k / 3
        + 6 * 2 * k * k
        + (np - nf) * 2
        + nf * 4
        + np
        + k * 2 * np
        + 6 * 2 * k
        + 6 * 2 * k * (2 + nf);
    let predict = 4 + nf * 4 + 6 * (2 * (nf + 2) + 2) + 6 * 4;
    let model = if cfg.search == Search::Exact { 72 } else { 0 };
    let optimise = (evaluations * 44.0).round() as u64 + model;
    FlopCount {
        flops: observe + train + predict + optimise,
        observe,
        train,
        predict,
        optimise,
        tanh: k * nf + nf + nf + 6,
        atanh: 6 * k,
    }
}

/// Flops of one `tanh` of the predictor's approximation (its reduction, polynomial and
/// reconstruction, counted from `controller/src/predictor/transcendental.rs`).
pub const TANH_FLOPS: u64 = 53;

/// Flops of one `atanh` of the predictor's approximation (counted as [`TANH_FLOPS`]).
pub const ATANH_FLOPS: u64 = 40;

/// This CPU's measured arithmetic rates.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Rates {
    /// Peak rate: ten independent 4-lane FMA chains (AVX2 + FMA; a fused multiply-add
    /// counts 2 flops), Gflop/s. `null` where the CPU has no AVX2/FMA.
    pub peak_fma_gflops: Option<f64>,
    /// Four independent scalar multiply-add chains (no SIMD), Gflop/s.
    pub scalar_gflops: f64,
    /// One `Instant::now()` (ns).
    pub clock_ns: f64,
    /// One read of the thread's CPU clock (`CLOCK_THREAD_CPUTIME_ID`, a syscall; ns): what
    /// each of the two reads around `on_state`'s timed window costs the step.
    pub cpu_clock_ns: f64,
}

fn best_of<F: FnMut() -> f64>(mut f: F) -> f64 {
    (0..5).map(|_| f()).fold(f64::INFINITY, f64::min)
}

/// Ten independent chains `acc = acc·m + c` of 4-lane FMAs, `reps` rounds: 80 flops a
/// round. Returns a value depending on every chain (so nothing is optimised away).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fma_chains(reps: usize, m: f64, c: f64) -> f64 {
    use std::arch::x86_64::*;
    let (vm, vc) = (_mm256_set1_pd(m), _mm256_set1_pd(c));
    let mut acc = [_mm256_set1_pd(1.0); 10];
    for _ in 0..reps {
        for a in acc.iter_mut() {
            *a = _mm256_fmadd_pd(*a, vm, vc);
        }
    }
    let mut s = _mm256_setzero_pd();
    for a in acc {
        s = _mm256_add_pd(s, a);
    }
    let mut out = [0.0; 4];
    // SAFETY: `out` holds 4 f64.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), s) };
    out.iter().sum()
}

/// The peak FMA rate (Gflop/s), or `None` without AVX2 + FMA.
fn peak_fma() -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        const REPS: usize = 200_000;
        let secs = best_of(|| {
            let t = Instant::now();
            // SAFETY: AVX2 and FMA were detected just above.
            black_box(unsafe { fma_chains(REPS, black_box(0.999_999), black_box(1e-6)) });
            t.elapsed().as_secs_f64()
        });
        return Some((80 * REPS) as f64 / secs / 1e9);
    }
    None
}

/// Measures the rates (best of five runs of each loop, ~20 ms in all). The inputs pass
/// through `black_box`, so nothing is hoisted.
pub fn peak_rate() -> Rates {
    const N: usize = 48;
    const REPS: usize = 20_000;
    let mut a: Vec<f64> = (0..N).map(|i| 1.0 + i as f64 * 1e-3).collect();
    let mut b: Vec<f64> = (0..N).map(|i| 0.5 - i as f64 * 1e-4).collect();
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
    let clock_s = best_of(|| {
        let t = Instant::now();
        for _ in 0..REPS {
            black_box(Instant::now());
        }
        t.elapsed().as_secs_f64()
    });
    const CPU_REPS: usize = 20_000;
    let cpu_clock_s = best_of(|| {
        let t = Instant::now();
        for _ in 0..CPU_REPS {
            black_box(shared::clock::thread_cpu_ns());
        }
        t.elapsed().as_secs_f64()
    });
    Rates {
        peak_fma_gflops: peak_fma(),
        scalar_gflops: (2 * N * REPS) as f64 / ind_s / 1e9,
        clock_ns: clock_s / REPS as f64 * 1e9,
        cpu_clock_ns: cpu_clock_s / CPU_REPS as f64 * 1e9,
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
    /// The DP observer's step: from the observed keeper's entry to the ARMA keeper's
    /// (the filter, the dead-reckoning checks and the merged observation), timed by two
    /// probe keepers around it in this command only (two clock reads per step).
    pub observe: Stats,
    /// The whole per-tick body (`on_state`: validation, observer, keeper), from the core's
    /// start to its end, as `TimingSample::core_ns` in a HIL run.
    pub core: Stats,
    /// Heap allocations per counted `on_state` call (`null` without the counting
    /// allocator).
    pub allocations_per_step: Option<f64>,
    /// The kernels' code path the predictor took (`avx2+fma` or `scalar`).
    pub kernel_path: &'static str,
    /// Analytic floating-point operations per step (see [`flops_per_step`]), the
    /// transcendentals included ([`FlopCount::total`]).
    pub flops_per_step: u64,
    /// The same, split by stage.
    pub flops: FlopCount,
    /// Measured rates.
    pub rates: Rates,
    /// The rate the floor is taken at: the peak FMA rate (the scalar rate without AVX2).
    pub floor_gflops: f64,
    /// `flops_per_step / floor_gflops` (ns).
    pub floor_ns: f64,
    /// `core.p50 / floor_ns`.
    pub ratio_p50_to_floor: f64,
    /// The keeper's own clock reads per step × their cost (ns): what the stage timing costs.
    pub instrumentation_ns_per_step: f64,
    /// One `ControllerTick::rehearse` (ns): what the controller's pre-spin spends once
    /// per wait running the keeper's last step again; the fastest of 100 calls per
    /// episode, so with the caches already warm (a lower bound).
    pub rehearse_ns: f64,
    /// The busy wait before each step (µs; 0: none), [`Pacing::gap_us`].
    pub gap_us: u64,
    /// Whether each step was preceded by a rehearsal, [`Pacing::rehearse`].
    pub rehearsed: bool,
    /// Rehearsals that ran the last step again, all episodes: those before the steps
    /// (with [`Pacing::rehearse`]) and the 100 per episode timed for `rehearse_ns`.
    pub rehearsals: u64,
    /// Mean optimiser cost evaluations per counted step.
    pub mean_evaluations: f64,
    /// Scenario restarts needed.
    pub episodes: u64,
    /// The scenario.
    pub scenario: String,
    /// `/proc/loadavg`'s 1-minute load when the run ended (other work on the machine).
    pub loadavg_1m: Option<f64>,
}

/// Clock reads per optimising step: the ARMA keeper's four (train | predict |
/// optimise) and the observer probes' two.
pub const KEEPER_CLOCK_READS: f64 = 6.0;

/// `/proc/loadavg`'s 1-minute load, if readable.
pub fn loadavg() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A keeper wrapper that stores the monotonic time each step enters it (`bench core`'s
/// probe for the observer stage: one outside the observed keeper, one inside it).
struct Entered<'a, K> {
    inner: K,
    at: &'a Cell<u64>,
}

impl<K: controller::station::StationKeeper> controller::station::StationKeeper for Entered<'_, K> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn step(&mut self, obs: &controller::station::Observation) -> controller::station::Decision {
        self.at.set(monotonic_ns());
        self.inner.step(obs)
    }
    fn rehearse(&mut self) {
        self.inner.rehearse()
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// Calls of `ControllerTick::rehearse` timed per episode.
const REHEARSE_REPS: usize = 100;

/// What comes before each measured step: back to back by default, as the core's own
/// speed; with a gap, as a controller that busy-polls for a state due every `gap_us`
/// (the host evicts the working set meanwhile, see `docs/hil-results.md`); with a
/// rehearsal, as the controller's pre-spin does just before the state.
#[derive(Debug, Clone, Copy, Default)]
pub struct Pacing {
    /// Busy wait before each step (µs; spin-loop hints, as `--busy-poll` waits).
    pub gap_us: u64,
    /// Rehearse the keeper's last step once just before each step
    /// (`ControllerTick::rehearse`, after the gap).
    pub rehearse: bool,
}

/// What one episode's per-tick loop accumulates.
struct Tally {
    h: [Histogram<u64>; 5],
    counted: u64,
    allocs: u64,
    evaluations: u64,
    /// The fastest `ControllerTick::rehearse` seen (ns; caches already warm: a lower bound).
    rehearse_ns: f64,
    /// Rehearsals that ran the last step again (`Arma::rehearsals`), all episodes.
    rehearsals: u64,
}

/// Runs `steps` steady-state steps of the controller's per-tick body around the ARMA
/// keeper built from `cfg` on scenario `sc`, each step paced by `pacing`.
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    cfg: &ArmaConfig,
    steps: u64,
    pacing: Pacing,
) -> Result<CoreReport, RunError> {
    let gap_ns = pacing.gap_us.saturating_mul(1_000);
    let units = vessel.units();
    let dt_s = units.time_to_si(sc.scenario.dt);
    let per_episode = sc.steps().max(1);
    let limits = Limits::for_vessel(units, sc.scenario.dt);
    let mut t = Tally {
        h: [
            histogram(),
            histogram(),
            histogram(),
            histogram(),
            histogram(),
        ],
        counted: 0,
        allocs: 0,
        evaluations: 0,
        rehearse_ns: f64::INFINITY,
        rehearsals: 0,
    };
    let mut episodes = 0u64;
    let counting = thread_allocations().is_some();
    let mut path = controller::predictor::Path::Scalar;
    while t.counted < steps {
        episodes += 1;
        let mut sim = scenario_simulator(sc, vessel)?;
        let arma = controller::cli::build_arma(cfg.clone(), sc, vessel)?;
        path = arma.predictor().path();
        let (outer_at, inner_at) = (Cell::new(0u64), Cell::new(0u64));
        let inner = Entered {
            inner: arma,
            at: &inner_at,
        };
        let mut keeper = Entered {
            inner: controller::cli::observed(inner, &cfg.observer, cfg.limits, sc, vessel),
            at: &outer_at,
        };
        let mut tick = ControllerTick::new(&mut keeper, units, None).with_limits(limits);
        let mut auto_steps = 0u64;
        for seq in 0..per_episode {
            if t.counted >= steps {
                break;
            }
            let mut s = state_sample(units, &sim.state, sim.inputs, sim.t_s);
            s.seq = seq;
            s.flags = state_flags::SOURCE_SIM | state_flags::VALID;
            if gap_ns > 0 {
                let until = monotonic_ns().saturating_add(gap_ns);
                while monotonic_ns() < until {
                    std::hint::spin_loop();
                }
            }
            if pacing.rehearse {
                tick.rehearse();
            }
            s.t_pub_ns = monotonic_ns();
            let a0 = if counting { thread_allocations() } else { None };
            let recv = monotonic_ns();
            let (cmd, timing) = tick.on_state(black_box(&s), recv, recv);
            let a1 = if counting { thread_allocations() } else { None };
            if cmd.mode == Mode::Auto as u32 {
                auto_steps += 1;
                // The first optimising steps of an episode are warm-up (first training).
                if auto_steps > 2 {
                    t.counted += 1;
                    t.evaluations += u64::from(timing.optimiser_iterations);
                    let v = [
                        timing.train_ns,
                        timing.predict_ns,
                        timing.optimise_ns,
                        timing.core_ns,
                        inner_at.get().saturating_sub(outer_at.get()),
                    ];
                    for (hist, v) in t.h.iter_mut().zip(v) {
                        hist.saturating_record(v.max(1));
                    }
                    if let (Some(a0), Some(a1)) = (a0, a1) {
                        // `thread_allocations` itself allocates once (its probe box).
                        t.allocs += a1.saturating_sub(a0).saturating_sub(1);
                    }
                }
            }
            sim.step(clamp_to_vessel(vessel, [cmd.rudder, cmd.thrust]), dt_s)?;
        }
        // What the pre-spin's rehearsal costs (`StationKeeper::rehearse`).
        let w0 = Instant::now();
        for _ in 0..REHEARSE_REPS {
            black_box(&mut tick).rehearse();
        }
        t.rehearse_ns = t
            .rehearse_ns
            .min(w0.elapsed().as_secs_f64() * 1e9 / REHEARSE_REPS as f64);
        t.rehearsals += keeper.inner.inner().inner.rehearsals();
    }
    let rates = peak_rate();
    let counted = t.counted;
    let mean_evaluations = t.evaluations as f64 / counted.max(1) as f64;
    let flops = flops_per_step(cfg, mean_evaluations);
    let total = flops.total();
    let floor_gflops = rates.peak_fma_gflops.unwrap_or(rates.scalar_gflops);
    let floor_ns = total as f64 / floor_gflops;
    let core = stats(&t.h[3]);
    Ok(CoreReport {
        steps: counted,
        train: stats(&t.h[0]),
        predict: stats(&t.h[1]),
        optimise: stats(&t.h[2]),
        observe: stats(&t.h[4]),
        core,
        allocations_per_step: counting.then(|| t.allocs as f64 / counted.max(1) as f64),
        kernel_path: path.name(),
        flops_per_step: total,
        flops,
        rates,
        floor_gflops,
        floor_ns,
        ratio_p50_to_floor: core.p50 as f64 / floor_ns,
        instrumentation_ns_per_step: KEEPER_CLOCK_READS * rates.clock_ns,
        rehearse_ns: t.rehearse_ns,
        gap_us: pacing.gap_us,
        rehearsed: pacing.rehearse,
        rehearsals: t.rehearsals,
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
        assert_eq!(f.flops, f.observe + f.train + f.predict + f.optimise);
        // Defaults: K = 15, P = 47: the Gram matrix alone is 120 · 94 = 11 280 flops.
        assert!(f.train > 11_280 && f.train < 40_000, "{f:?}");
        let mut big = base.clone();
        big.predictor.k = 30;
        let g = flops_per_step(&big, 2.0);
        assert!(g.train as f64 > 2.5 * f.train as f64, "{f:?} {g:?}");
        let mut wide = base;
        wide.predictor.n_f = 15;
        let w = flops_per_step(&wide, 2.0);
        assert!(w.train > f.train && w.tanh > f.tanh && w.atanh == f.atanh);
        assert!(f.total() > f.flops);
    }

    /// The commands (bits) of a closed-loop run of `controller run`'s keeper stack on
    /// `sc`, with `rehearsals` rehearsals before every step, and how many of them ran.
    fn closed_loop(sc: &Scenario, v: &VesselConfig, rehearsals: usize) -> (Vec<[u64; 2]>, u64) {
        let units = v.units();
        let dt_s = units.time_to_si(sc.scenario.dt);
        let cfg = ArmaConfig {
            weights: controller::cost::CostWeights::for_scenario(sc),
            ..ArmaConfig::default()
        };
        let arma = controller::cli::build_arma(cfg.clone(), sc, v).expect("keeper");
        let mut keeper = controller::cli::observed(arma, &cfg.observer, cfg.limits, sc, v);
        let mut sim = scenario_simulator(sc, v).expect("plant");
        let mut out = Vec::new();
        let mut tick = ControllerTick::new(&mut keeper, units, None)
            .with_limits(Limits::for_vessel(units, sc.scenario.dt));
        for seq in 0..sc.steps() {
            for _ in 0..rehearsals {
                tick.rehearse();
            }
            let mut s = state_sample(units, &sim.state, sim.inputs, sim.t_s);
            s.seq = seq;
            s.flags = state_flags::SOURCE_SIM | state_flags::VALID;
            let (cmd, _) = tick.on_state(&s, 0, 0);
            out.push([cmd.rudder.to_bits(), cmd.thrust.to_bits()]);
            sim.step(clamp_to_vessel(v, [cmd.rudder, cmd.thrust]), dt_s)
                .expect("steps");
        }
        (out, keeper.inner().rehearsals())
    }

    /// Catches a rehearsal (the pre-spin's, `ControllerTick::rehearse`) that changes
    /// what the ARMA keeper holds — a training that is not a pure function of its
    /// window, the guidance's state or the window's push run again (each checked to
    /// fail here) — or that never runs: `controller run`'s keeper stack, rehearsed twice
    /// before every step, commands bit for bit what it commands unrehearsed, in closed
    /// loop with the plant, on a turning current under weathervane heading (the
    /// guidance's state moves) and on GNSS + gyro only; and its rehearsals ran on nearly
    /// every step. (A filter stepped in place instead of on a copy does not change these
    /// commands: `the_rehearsal_reaches_the_inner_keeper_and_leaves_the_filter_as_it_was`
    /// catches it.)
    #[test]
    fn rehearsed_steps_command_bit_for_bit_what_unrehearsed_ones_do() {
        let v = VesselConfig::mariner();
        for name in ["current-turn.toml", "dp-disturbed-gnss-gyro.toml"] {
            let path = format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
            let sc = Scenario::resolve(&path).expect("scenario");
            let (plain, none) = closed_loop(&sc, &v, 0);
            let (rehearsed, ran) = closed_loop(&sc, &v, 2);
            assert_eq!(none, 0);
            assert!(plain.len() > 1_000, "{name}: {} steps", plain.len());
            let first = plain.iter().zip(&rehearsed).position(|(a, b)| a != b);
            assert_eq!(
                first, None,
                "{name}: the first rehearsed command that differs"
            );
            let steps = plain.len() as u64;
            assert!(
                ran > 2 * (steps - 100),
                "{name}: {ran} rehearsals over {steps} steps"
            );
        }
    }

    /// Catches a core benchmark that counts warm-up steps, skips the optimiser or loses
    /// the stage times (the observer's included: probes swapped or not entered read 0,
    /// recorded as 1): a short run on the built-in scenario counts exactly the requested
    /// steps, restarts the scenario to get them, and every stage has a time.
    #[test]
    fn short_run_counts_steady_state_steps() {
        let sc = Scenario::builtin("dp-calm").expect("built-in");
        let v = VesselConfig::mariner();
        let n = sc.steps() + 100;
        let r = run(&sc, &v, &ArmaConfig::default(), n, Pacing::default()).expect("runs");
        assert_eq!(r.steps, n);
        assert_eq!(r.episodes, 2);
        assert!(r.train.p50 > 0 && r.predict.p50 > 0 && r.optimise.p50 > 0);
        assert!(r.core.p50 >= r.train.p50);
        // The observer's stage is timed (its probes entered in order) and inside the core.
        assert!(r.observe.p50 > 1 && r.observe.p50 < r.core.p50, "{r:?}");
        assert!(
            r.mean_evaluations >= 1.0 && r.mean_evaluations <= 2.0,
            "{r:?}"
        );
        assert!(r.rates.scalar_gflops > 0.0 && r.floor_ns > 0.0);
        assert!(r.floor_gflops >= r.rates.scalar_gflops * 0.5, "{r:?}");
    }
}
