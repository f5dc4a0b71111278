//! Proves that the predictor does not allocate per step: a counting global allocator
//! records allocations made on this test's thread while push + train + predict run.

use controller::{Decomposition, Predictor, PredictorConfig, TrainingMethod};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn armed() -> bool {
    ARMED.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc_zeroed(layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A crude, allocation-free sample source: a ship weaving with a sinusoidal rudder.
fn sample(k: usize) -> ([f64; 2], [f64; 6]) {
    let t = k as f64 * 0.04;
    let d = 0.2 * (0.3 * t).sin();
    let x0 = 0.02 * (0.05 * t).sin();
    let psi = -0.6 * (0.3 * t).cos() + 0.1 * t;
    let y = [
        t,
        0.3 * (0.3 * t).sin() + 0.05 * t,
        psi,
        1.0 + 0.01 * (0.05 * t).sin(),
        -0.02 * (0.3 * t).sin(),
        0.18 * (0.3 * t).sin() + 0.1,
    ];
    ([d, x0], y)
}

fn count_allocations(cfg: PredictorConfig, dec: Option<Decomposition>) -> u64 {
    let mut p = Predictor::new(cfg, dec).expect("valid config");
    // Warm-up: fill the window and train once.
    let mut k = 0;
    while !p.is_ready() {
        let (u, y) = sample(k);
        p.push(u, y).expect("valid sample");
        k += 1;
    }
    p.train().expect("trains");
    let mut sink = 0.0;
    ALLOCS.store(0, Ordering::Relaxed);
    ARMED.with(|a| a.set(true));
    for _ in 0..2_000 {
        let (u, y) = sample(k);
        k += 1;
        let _ = p.push(u, y);
        let _ = p.push([f64::NAN, 0.0], y); // a rejection must not allocate either
        let _ = p.train();
        for c in 0..50 {
            let cand = [u[0] + 0.001 * c as f64, u[1]];
            sink += p.predict(cand)[2];
        }
        if let Some(mut lag) = p.lag_state() {
            for _ in 0..10 {
                sink += p.rollout_step(&mut lag, u)[0];
            }
            sink += p.predict_from(&lag, u)[1];
        }
    }
    ARMED.with(|a| a.set(false));
    assert!(sink.is_finite());
    assert!(p.is_trained());
    ALLOCS.load(Ordering::Relaxed)
}

#[test]
fn predictor_steps_do_not_allocate() {
    let dec = Decomposition {
        rudder: [0.0, 1e-5, 5e-4, 0.0, 3e-3, 2.7e-2],
        thrust: [8e-4, 0.0, 0.0, 4e-2, 0.0, 0.0],
    };
    for method in [
        TrainingMethod::DualRidge,
        TrainingMethod::PrimalRidge,
        TrainingMethod::GaussNewton,
    ] {
        let cfg = PredictorConfig {
            method,
            ..Default::default()
        };
        assert_eq!(count_allocations(cfg.clone(), None), 0, "{method:?}");
        assert_eq!(
            count_allocations(cfg, Some(dec)),
            0,
            "{method:?} + decomposition"
        );
    }
    // The largest configuration too.
    let big = PredictorConfig {
        k: 32,
        m_u: 8,
        m_y: 8,
        n_f: 16,
        ..Default::default()
    };
    assert_eq!(count_allocations(big, Some(dec)), 0, "largest sizes");
}
