//! Per-step cost of the ARMA functional-link predictor: `train` and `predict` measured
//! separately for each training method, on a window from a toy weaving ship.

use controller::{Predictor, PredictorConfig, TrainingMethod};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// Toy ship state after `n` steps of a sinusoidal rudder (first-order yaw, explicit Euler).
fn warmed_up(method: TrainingMethod) -> Predictor {
    let cfg = PredictorConfig {
        method,
        ..Default::default()
    };
    let mut p = Predictor::new(cfg, None).expect("valid config");
    let dt = 0.04;
    let mut s = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0_f64];
    for k in 0..200 {
        let d = 0.25 * (0.02 * k as f64).sin();
        let x0 = 0.01 * (0.01 * k as f64).sin();
        let [_, _, psi, u, v, r] = s;
        let ds = [
            u * psi.cos() - v * psi.sin(),
            u * psi.sin() + v * psi.cos(),
            r,
            x0 + 0.1 * (1.0 - u) - 0.3 * r * r,
            (-v - 0.3 * r + 0.05 * d) / 0.5,
            (u * u * d - u * r - 2.0 * r * r * r) / 1.5,
        ];
        for i in 0..6 {
            s[i] += dt * ds[i];
        }
        p.push([d, x0], s).expect("valid sample");
        if p.is_ready() {
            p.train().expect("trains");
        }
    }
    p
}

fn bench(c: &mut Criterion) {
    for method in [
        TrainingMethod::DualRidge,
        TrainingMethod::PrimalRidge,
        TrainingMethod::GaussNewton,
    ] {
        let mut p = warmed_up(method);
        c.bench_function(&format!("train/{method:?}"), |b| {
            b.iter(|| p.train().expect("trains"))
        });
        let u = p.lag_state().expect("has samples").latest_input();
        c.bench_function(&format!("predict/{method:?}"), |b| {
            b.iter(|| p.predict(black_box([u[0] + 0.01, u[1]])))
        });
    }
    let p = warmed_up(TrainingMethod::DualRidge);
    let lag = p.lag_state().expect("has samples");
    let u = lag.latest_input();
    c.bench_function("predict_from/DualRidge", |b| {
        b.iter(|| p.predict_from(black_box(&lag), black_box(u)))
    });
    c.bench_function("rollout_10_steps/DualRidge", |b| {
        b.iter(|| {
            let mut l = lag;
            let mut y = [0.0; 6];
            for _ in 0..10 {
                y = p.rollout_step(&mut l, black_box(u));
            }
            y
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
