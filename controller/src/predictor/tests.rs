//! Unit tests of the predictor against a small toy nonlinear ship (never the real plant).

use super::*;

/// Toy non-dimensional ship: first-order nonlinear Nomoto yaw, surge decay with turn speed
/// loss, a first-order sway lag, and the ground kinematics (eqs. 16–18).
mod toy {
    pub const DT: f64 = 0.04;
    const K: f64 = 1.0;
    const T: f64 = 1.5;
    const ALPHA: f64 = 2.0;
    const DU: f64 = 0.1;
    const CUR: f64 = 0.3;
    const TV: f64 = 0.5;
    const CVR: f64 = 0.3;
    const YD: f64 = 0.05;

    pub fn deriv(s: &[f64; 6], d: f64, x0: f64) -> [f64; 6] {
        let [_, _, psi, u, v, r] = *s;
        let (sn, cs) = psi.sin_cos();
        [
            u * cs - v * sn,
            u * sn + v * cs,
            r,
            x0 + DU * (1.0 - u) - CUR * r * r,
            (-v - CVR * r + YD * d) / TV,
            (K * u * u * d - u * r - ALPHA * r * r * r) / T,
        ]
    }

    /// One RK4 step with the inputs held over the step.
    pub fn step(s: &[f64; 6], d: f64, x0: f64) -> [f64; 6] {
        let add = |a: &[f64; 6], k: &[f64; 6], h: f64| {
            let mut o = *a;
            for i in 0..6 {
                o[i] += h * k[i];
            }
            o
        };
        let k1 = deriv(s, d, x0);
        let k2 = deriv(&add(s, &k1, DT / 2.0), d, x0);
        let k3 = deriv(&add(s, &k2, DT / 2.0), d, x0);
        let k4 = deriv(&add(s, &k3, DT), d, x0);
        let mut o = *s;
        for i in 0..6 {
            o[i] += DT / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        o
    }

    pub const START: [f64; 6] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];

    /// The decomposition a step test on the toy gives, at steady straight sailing.
    pub fn decomposition() -> crate::Decomposition {
        let base = step(&START, 0.0, 0.0);
        let h = 1e-4;
        let dr = step(&START, h, 0.0);
        let dt = step(&START, 0.0, h);
        let mut rudder = [0.0; 6];
        let mut thrust = [0.0; 6];
        for i in 0..6 {
            rudder[i] = (dr[i] - base[i]) / h;
            thrust[i] = (dt[i] - base[i]) / h;
        }
        crate::Decomposition { rudder, thrust }
    }
}

const DEG: f64 = std::f64::consts::PI / 180.0;
const RUDDER_RATE: f64 = 2.0 * DEG;

#[derive(Debug, Clone, Copy)]
enum Manoeuvre {
    /// 15°/10° zigzag after a straight run; thrust pulses to excite surge.
    Zigzag,
    /// Rudder to 15° and held (turning circle).
    Turn,
    /// Straight, then hold rudder at a constant angle.
    Hold(f64),
}

#[derive(Debug, Default, Clone)]
struct Stats {
    n: usize,
    sum: [f64; 6],
    max: [f64; 6],
    /// Mean |error| of x, y, ψ per quarter of the run.
    quarter: [[f64; 3]; 4],
    quarter_n: [usize; 4],
}

impl Stats {
    fn mean(&self, l: usize) -> f64 {
        self.sum[l] / self.n as f64
    }
}

/// Runs the toy ship through a manoeuvre, predicting every step one step ahead.
fn run(
    cfg: &PredictorConfig,
    dec: Option<Decomposition>,
    man: Manoeuvre,
    steps: usize,
    wrap: bool,
) -> (Stats, Predictor, [f64; 6], [f64; 2]) {
    let mut p = Predictor::new(cfg.clone(), dec).unwrap();
    let mut s = toy::START;
    let (mut d, mut dsign) = (0.0_f64, 1.0);
    let mut st = Stats::default();
    let mut x0 = 0.0_f64;
    for k in 0..steps {
        let target = match man {
            Manoeuvre::Zigzag if k < 100 => 0.0,
            Manoeuvre::Zigzag => {
                if s[2] > 10.0 * DEG && dsign > 0.0 {
                    dsign = -1.0;
                } else if s[2] < -10.0 * DEG && dsign < 0.0 {
                    dsign = 1.0;
                }
                15.0 * DEG * dsign
            }
            Manoeuvre::Turn => {
                if k < 100 {
                    0.0
                } else {
                    15.0 * DEG
                }
            }
            Manoeuvre::Hold(a) => {
                if k < 50 {
                    0.0
                } else {
                    a
                }
            }
        };
        d += (target - d).clamp(-RUDDER_RATE, RUDDER_RATE);
        if let Manoeuvre::Zigzag = man {
            // Slow thrust pulses within ±0.05, changing at most 0.005 per step.
            let xt = if (k / 700) % 2 == 1 { 0.03 } else { 0.0 };
            x0 += (xt - x0).clamp(-0.002, 0.002);
        }
        let pred = p.is_trained().then(|| p.predict([d, x0]));
        s = toy::step(&s, d, x0);
        if let Some(pr) = pred {
            st.n += 1;
            let qi = (4 * k / steps).min(3);
            st.quarter_n[qi] += 1;
            for l in 0..6 {
                let mut e = pr[l] - s[l];
                if l == 2 {
                    e = wrap_pi(e);
                }
                let e = e.abs();
                st.sum[l] += e;
                st.max[l] = st.max[l].max(e);
                if l < 3 {
                    st.quarter[qi][l] += e;
                }
            }
        }
        let mut meas = s;
        if wrap {
            meas[2] = wrap_pi(meas[2]);
        }
        p.push([d, x0], meas).unwrap();
        if p.is_ready() {
            p.train().unwrap();
        }
    }
    for q in 0..4 {
        for l in 0..3 {
            st.quarter[q][l] /= st.quarter_n[q].max(1) as f64;
        }
    }
    (st, p, s, [d, x0])
}

fn cfg_with(method: TrainingMethod) -> PredictorConfig {
    PredictorConfig {
        method,
        ..Default::default()
    }
}

const METHODS: [TrainingMethod; 3] = [
    TrainingMethod::DualRidge,
    TrainingMethod::PrimalRidge,
    TrainingMethod::GaussNewton,
];

fn print_stats(name: &str, st: &Stats) {
    println!(
        "{name:<34} mean|e| x {:.2e} y {:.2e} psi {:.2e} u {:.2e} v {:.2e} r {:.2e} | max x {:.2e} y {:.2e} psi {:.2e}",
        st.mean(0), st.mean(1), st.mean(2), st.mean(3), st.mean(4), st.mean(5),
        st.max[0], st.max[1], st.max[2]
    );
}

#[test]
fn zigzag_one_step_prediction_is_accurate_for_every_method() {
    for m in METHODS {
        for dec in [None, Some(toy::decomposition())] {
            let (st, p, _, _) = run(&cfg_with(m), dec, Manoeuvre::Zigzag, 3000, false);
            print_stats(&format!("zigzag {m:?} dec={}", dec.is_some()), &st);
            assert_eq!(p.rejected_count(), 0);
            // Paper: mean |e_y| 0.29 % L, max ≈ 1 % L; mean |e_ψ| 0.0038 rad, max 0.045.
            // Here: well under 0.1 % L and 1 mrad at worst.
            assert!(st.max[0] < 1e-3 && st.max[1] < 1e-3, "{m:?}: {st:?}");
            assert!(st.max[2] < 1e-3, "{m:?}: {st:?}");
            assert!(st.mean(0) < 5e-5 && st.mean(1) < 5e-5, "{m:?}: {st:?}");
            assert!(st.mean(2) < 5e-5, "{m:?}: {st:?}");
        }
    }
}

#[test]
fn turning_circle_one_step_prediction_is_accurate_across_the_heading_cut() {
    for m in METHODS {
        // ψ fed wrapped into (−π, π]: the window must unwrap it.
        let (st, _, s, _) = run(&cfg_with(m), None, Manoeuvre::Turn, 3000, true);
        print_stats(&format!("turn {m:?}"), &st);
        assert!(
            s[2] > 4.0 * std::f64::consts::PI,
            "the toy must turn twice: {}",
            s[2]
        );
        assert!(st.max[0] < 1e-3 && st.max[1] < 1e-3, "{m:?}: {st:?}");
        assert!(st.max[2] < 1e-3, "{m:?}: {st:?}");
        assert!(st.mean(0) < 5e-5 && st.mean(1) < 5e-5 && st.mean(2) < 5e-5);
    }
}

#[test]
fn error_stays_bounded_over_a_long_run() {
    let (st, ..) = run(
        &PredictorConfig::default(),
        None,
        Manoeuvre::Zigzag,
        24_000,
        true,
    );
    print_stats("zigzag 24000 steps", &st);
    for q in &st.quarter {
        println!(
            "quarter mean |e| x {:.2e} y {:.2e} psi {:.2e}",
            q[0], q[1], q[2]
        );
    }
    for l in 0..3 {
        // No growth: the last quarter is no worse than twice the second (the first holds
        // the straight-run warm-up).
        assert!(
            st.quarter[3][l] <= 2.0 * st.quarter[1][l] + 1e-9,
            "output {l}: {:?}",
            st.quarter
        );
    }
    assert!(
        st.max[0] < 1e-3 && st.max[1] < 1e-3 && st.max[2] < 1e-3,
        "{st:?}"
    );
}

/// The dual ridge predicts in its dual form (`c + Σ α_i Φc_i·(φ − μ)`, weights never
/// formed), the primal ridge from formed weights: the same estimator, so the predictions
/// agree to 1e-9. Catches a dual-form cache that drops the candidate columns' `−μ` part,
/// uses uncentred rows or the wrong output's coefficients.
#[test]
fn dual_and_primal_ridge_give_the_same_predictions() {
    let (a, pa, _, u) = run(
        &cfg_with(TrainingMethod::DualRidge),
        None,
        Manoeuvre::Zigzag,
        800,
        false,
    );
    let (b, pb, _, _) = run(
        &cfg_with(TrainingMethod::PrimalRidge),
        None,
        Manoeuvre::Zigzag,
        800,
        false,
    );
    let (ya, yb) = (pa.predict(u), pb.predict(u));
    for l in 0..6 {
        assert!((ya[l] - yb[l]).abs() < 1e-9, "{ya:?} vs {yb:?}");
        assert!((a.mean(l) - b.mean(l)).abs() <= 1e-3 * a.mean(l) + 1e-12);
    }
}

#[test]
fn predict_from_and_rollout_agree_with_predict() {
    let (_, p, s, u) = run(
        &PredictorConfig::default(),
        None,
        Manoeuvre::Zigzag,
        700,
        true,
    );
    let lag = p.lag_state().unwrap();
    for du in [-2.0 * DEG, 0.0, 1.0 * DEG] {
        let cand = [u[0] + du, u[1] + 0.001];
        let a = p.predict(cand);
        let b = p.predict_from(&lag, cand);
        for l in 0..6 {
            assert!((a[l] - b[l]).abs() < 1e-12, "{a:?} vs {b:?}");
        }
    }
    // Ten steps ahead, holding the command: recursive roll-out tracks the toy.
    let mut lag2 = lag;
    let mut truth = s;
    let mut first = [0.0; 6];
    for h in 0..10 {
        let y = p.rollout_step(&mut lag2, u);
        if h == 0 {
            first = y;
        }
        truth = toy::step(&truth, u[0], u[1]);
        assert!((y[0] - truth[0]).abs() < 1e-3, "h={h}: {y:?} vs {truth:?}");
        assert!((y[1] - truth[1]).abs() < 1e-3, "h={h}: {y:?} vs {truth:?}");
        assert!(
            wrap_pi(y[2] - truth[2]).abs() < 1e-3,
            "h={h}: {y:?} vs {truth:?}"
        );
    }
    assert_eq!(first, p.predict_from(&lag, u));
    // The roll-out did not touch the predictor.
    assert_eq!(p.lag_state().unwrap(), lag);
    assert_eq!(lag.latest_input(), u);
    assert!(wrap_pi(lag.latest_output()[2] - s[2]).abs() < 1e-12);
}

/// The failure described under eq. 20 and its cure: after more than `K + max(m_u, m_y)`
/// steps with constant inputs, a network without decomposition no longer responds to the
/// rudder; with the decomposition it does, with the right sign and size.
#[test]
fn decomposition_restores_the_response_to_the_rudder_after_constant_inputs() {
    let cfg = PredictorConfig::default();
    let hold = 10.0 * DEG;
    let steps = 50 + 5 + 3 * cfg.window_len() + 200;
    let dec = toy::decomposition();
    let mut errs = [0.0; 2];
    for with in [false, true] {
        let (_, p, s, u) = run(
            &cfg,
            with.then_some(dec),
            Manoeuvre::Hold(hold),
            steps,
            false,
        );
        assert_eq!(u[0], hold);
        let h = 1.0 * DEG;
        let (yp, ym) = (p.predict([hold + h, 0.0]), p.predict([hold - h, 0.0]));
        let (tp, tm) = (toy::step(&s, hold + h, 0.0), toy::step(&s, hold - h, 0.0));
        let sens: Vec<f64> = (0..6).map(|l| (yp[l] - ym[l]) / (2.0 * h)).collect();
        let truth: Vec<f64> = (0..6).map(|l| (tp[l] - tm[l]) / (2.0 * h)).collect();
        println!("decomposition {with}: d/dδ predicted {sens:?}\n   true {truth:?}");
        // The next actual command step (+2°) after the hold: error in the predicted r.
        let step = hold + 2.0 * DEG;
        let err_r = (p.predict([step, 0.0])[5] - toy::step(&s, step, 0.0)[5]).abs();
        println!("  |error in r| one step after a 2° rudder step: {err_r:.3e}");
        if with {
            errs[1] = err_r;
        } else {
            errs[0] = err_r;
        }
        if !with {
            for l in 0..6 {
                assert!(sens[l].abs() < 1e-12, "output {l} still responds: {sens:?}");
            }
        } else {
            // ψ, v, r: the rudder's direct effects. (u's response to the rudder in a turn is
            // a state-dependent speed loss that a constant decomposition does not hold.)
            for l in [2, 4, 5] {
                assert_eq!(sens[l].signum(), truth[l].signum(), "output {l}");
                let ratio = sens[l] / truth[l];
                assert!((0.7..1.3).contains(&ratio), "output {l}: ratio {ratio}");
            }
            let ex = ((sens[0] - truth[0]).powi(2) + (sens[1] - truth[1]).powi(2)).sqrt();
            let nx = (truth[0].powi(2) + truth[1].powi(2)).sqrt();
            assert!(ex < 0.3 * nx, "position sensitivity {ex} vs {nx}");
            // Thrust, too: the surge response to X°.
            let hx = 0.005;
            let su = (p.predict([hold, hx])[3] - p.predict([hold, -hx])[3]) / (2.0 * hx);
            let tu = (toy::step(&s, hold, hx)[3] - toy::step(&s, hold, -hx)[3]) / (2.0 * hx);
            assert!((0.7..1.3).contains(&(su / tu)), "surge {su} vs {tu}");
        }
    }
    assert!(
        errs[1] < 0.2 * errs[0],
        "decomposition must cut the error: {errs:?}"
    );
}

#[test]
fn ship_holding_still_does_not_divide_by_zero() {
    let mut p = Predictor::new(PredictorConfig::default(), Some(toy::decomposition())).unwrap();
    let y = [3.0, -2.0, 0.5, 0.0, 0.0, 0.0];
    for _ in 0..40 {
        p.push([0.0, 0.0], y).unwrap();
        if p.is_ready() {
            p.train().unwrap();
        }
    }
    let pred = p.predict([0.0, 0.0]);
    for l in 0..6 {
        assert!(pred[l].is_finite());
        assert!((pred[l] - y[l]).abs() < 1e-12, "{pred:?}");
    }
    let moved = p.predict([2.0 * DEG, 0.0]);
    assert!(moved.iter().all(|v| v.is_finite()));
    assert!(
        moved[5] > 0.0,
        "starboard rudder must give r > 0: {moved:?}"
    );
}

#[test]
fn bad_samples_are_rejected_counted_and_not_trained_on() {
    let (_, mut p, s, u) = run(
        &PredictorConfig::default(),
        None,
        Manoeuvre::Zigzag,
        600,
        false,
    );
    let before = p.predict(u);
    let lag = p.lag_state();
    let mut bad = s;
    bad[4] = f64::NAN;
    assert_eq!(p.push(u, bad), Err(Rejection::NonFinite { field: "v" }));
    assert!(matches!(
        p.push([f64::INFINITY, 0.0], s),
        Err(Rejection::NonFinite { field: "rudder" })
    ));
    let mut absurd = s;
    absurd[5] = 1e9;
    assert!(matches!(
        p.push(u, absurd),
        Err(Rejection::OutOfRange { field: "r", .. })
    ));
    let mut jump = s;
    jump[0] += 50.0;
    assert!(matches!(
        p.push(u, jump),
        Err(Rejection::Jump { field: "x_g", .. })
    ));
    assert_eq!(p.rejected_count(), 4);
    assert_eq!(p.lag_state(), lag);
    assert_eq!(p.predict(u), before);
    p.train().unwrap();
    assert_eq!(p.predict(u), before, "retraining on the unchanged window");
    assert!(p.predict(u).iter().all(|v| v.is_finite()));
    // A persistent jump (re-datumed position) restarts the window.
    for _ in 0..p.config().limits.jump_reset_after - 2 {
        assert!(p.push(u, jump).is_err());
    }
    assert!(p.push(u, jump).is_ok());
    assert_eq!(p.reset_count(), 1);
    assert_eq!(p.samples(), 1);
    assert!(!p.is_trained());
    assert_eq!(p.predict(u), jump, "persistence until retrained");
}

#[test]
fn errors_are_reported() {
    let cfg = PredictorConfig {
        n_f: 17,
        ..Default::default()
    };
    let e = Predictor::new(cfg, None).unwrap_err();
    assert!(e.to_string().contains("n_f"), "{e}");
    let mut d = toy::decomposition();
    d.rudder[5] = f64::INFINITY;
    assert!(matches!(
        Predictor::new(PredictorConfig::default(), Some(d)),
        Err(PredictorError::Decomposition {
            field: "decomposition.rudder[5] (r)"
        })
    ));
    let mut p = Predictor::new(PredictorConfig::default(), None).unwrap();
    assert_eq!(p.predict([0.0, 0.0]), [0.0; 6]);
    assert!(p.lag_state().is_none());
    p.push([0.0, 0.0], toy::START).unwrap();
    assert_eq!(
        p.train(),
        Err(PredictorError::NotReady { have: 1, need: 20 })
    );
}

/// The SIMD (AVX2 + FMA) and scalar kernel paths train the same network: two predictors
/// fed the same 600 zigzag samples, one forced onto the scalar path, predict the same
/// outputs after every training to 1e-9 (absolute, non-dimensional; the paths differ only
/// in rounding, amplified by the ridge system's conditioning). Catches a vector kernel
/// that drops a tail, mixes lanes or skips the padding rule. Skipped in effect (both
/// predictors scalar) on a CPU without AVX2/FMA.
#[test]
fn scalar_and_simd_paths_predict_the_same() {
    let cfg = cfg_with(TrainingMethod::DualRidge);
    let mut fast = Predictor::new(cfg.clone(), Some(toy::decomposition())).unwrap();
    let mut slow = Predictor::new(cfg, Some(toy::decomposition())).unwrap();
    slow.set_path(Path::Scalar);
    assert_eq!(slow.path(), Path::Scalar);
    assert_eq!(fast.path(), Path::detect());
    let mut s = toy::START;
    let mut worst: f64 = 0.0;
    for k in 0..600u32 {
        let d = if (k / 40) % 2 == 0 { 0.3 } else { -0.3 };
        let u = [d, 0.0];
        s = toy::step(&s, u[0], u[1]);
        fast.push(u, s).unwrap();
        slow.push(u, s).unwrap();
        if fast.is_ready() {
            fast.train().unwrap();
            slow.train().unwrap();
            for cand in [[0.0, 0.0], [0.35, 0.01], [-0.35, -0.01]] {
                let (a, b) = (fast.predict(cand), slow.predict(cand));
                for l in 0..6 {
                    worst = worst.max((a[l] - b[l]).abs());
                }
            }
        }
    }
    assert!(worst < 1e-9, "largest difference {worst:e}");
    println!(
        "scalar vs {:?}: largest prediction difference {worst:e}",
        fast.path()
    );
}

/// A deferred push followed by a training (or by `refresh`) leaves the predictor exactly
/// as a plain push does: the same predictions, bit for bit, after every step of a zigzag,
/// through warm-up (refresh) and training alike. Catches a deferred push that loses or
/// reorders the sample, a `refresh` that does not refresh (warm-up predictions would stay
/// those of the previous sample), and a cache that depends on being refreshed twice.
#[test]
fn a_deferred_push_then_training_predicts_as_a_push_does() {
    let cfg = cfg_with(TrainingMethod::DualRidge);
    let mut plain = Predictor::new(cfg.clone(), Some(toy::decomposition())).unwrap();
    let mut deferred = Predictor::new(cfg, Some(toy::decomposition())).unwrap();
    let mut s = toy::START;
    for k in 0..200u32 {
        let d = if (k / 30) % 2 == 0 { 0.3 } else { -0.3 };
        let u = [d, 0.0];
        s = toy::step(&s, u[0], u[1]);
        plain.push(u, s).unwrap();
        deferred.push_deferred(u, s).unwrap();
        if plain.is_ready() {
            plain.train().unwrap();
            deferred.train().unwrap();
        } else {
            deferred.refresh();
        }
        for cand in [[0.0, 0.0], [0.35, 0.01]] {
            let (a, b) = (plain.predict(cand), deferred.predict(cand));
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "step {k}");
        }
    }
    assert!(plain.is_trained());
}

/// The AVX2 builds of training and of the prediction cache (`train_avx2`, `refresh_avx2`:
/// the same source compiled with 256-bit vectors) give bit for bit what the baseline build
/// of that source gives, on the same kernel path, step after step of a zigzag with the
/// decomposition: the trained model and every closed-loop figure do not depend on the
/// build. Catches a widened loop that reorders a sum or fuses a multiply-add, and a
/// dispatch that trains or refreshes anything else.
#[test]
fn the_avx2_builds_of_training_and_refresh_are_bit_identical() {
    if Path::detect() == Path::Scalar {
        return;
    }
    let cfg = cfg_with(TrainingMethod::DualRidge);
    let mut wide = Predictor::new(cfg.clone(), Some(toy::decomposition())).unwrap();
    let mut base = Predictor::new(cfg, Some(toy::decomposition())).unwrap();
    let model_bits = |p: &Predictor| {
        let m = &p.model;
        let mut v: Vec<u64> = m.alpha.iter().flatten().map(|x| x.to_bits()).collect();
        v.extend(
            m.phi_c
                .iter()
                .flatten()
                .chain(&m.mu)
                .chain(&m.c)
                .chain(&m.st)
                .map(|x| x.to_bits()),
        );
        v
    };
    let cache_bits = |p: &Predictor| {
        let c = &p.cache;
        let mut v: Vec<u64> =
            c.c.iter()
                .chain(&c.lin_rudder)
                .chain(&c.lin_thrust)
                .map(|x| x.to_bits())
                .collect();
        v.extend(
            c.w_u0
                .iter()
                .flatten()
                .chain(c.w_enh.iter().flatten())
                .map(|x| x.to_bits()),
        );
        v
    };
    let mut s = toy::START;
    let mut trained = 0;
    for k in 0..300u32 {
        let d = if (k / 35) % 2 == 0 { 0.3 } else { -0.3 };
        let u = [d, 0.01 * (k % 7) as f64];
        s = toy::step(&s, u[0], u[1]);
        wide.push_deferred(u, s).unwrap();
        base.push_deferred(u, s).unwrap();
        if wide.is_ready() {
            wide.train().unwrap();
            base.train_body().unwrap();
            assert_eq!(model_bits(&wide), model_bits(&base), "model after step {k}");
            trained += 1;
        }
        wide.refresh();
        base.refresh_body();
        assert!(wide.cache.valid && base.cache.valid);
        assert_eq!(cache_bits(&wide), cache_bits(&base), "cache after step {k}");
    }
    assert!(trained > 250 && wide.cache.net, "trained {trained} times");
}

/// Training's targets take the decomposition's linear terms at the heading the step
/// started from, through the rotation the window kept for that sample: each target is
/// bit for bit `(y − y_prev − linear_response(ψ_prev, Δu)) / s` recomputed from the
/// window here. Catches the kept rotation of the wrong sample (the step's end instead of
/// its start) and a rotation kept from another ψ than the unwrapped one.
#[test]
fn training_targets_use_the_rotation_of_each_steps_starting_heading() {
    let cfg = cfg_with(TrainingMethod::DualRidge);
    let dec = toy::decomposition();
    let mut p = Predictor::new(cfg, Some(dec)).unwrap();
    let mut s = toy::START;
    for k in 0..120u32 {
        let d = if (k / 20) % 2 == 0 { 0.35 } else { -0.35 };
        let u = [d, 0.02 * (k % 3) as f64];
        s = toy::step(&s, u[0], u[1]);
        p.push(u, s).unwrap();
        if !p.is_ready() {
            continue;
        }
        p.train().unwrap();
        let (w, mem) = (&p.window, p.cfg.memory());
        for i in 0..p.cfg.k {
            let t = mem + i;
            let (y, yp, ut, up) = (w.y(t), w.y(t - 1), w.u(t), w.u(t - 1));
            let lin = dec.linear_response(yp[PSI], [ut[0] - up[0], ut[1] - up[1]]);
            for l in 0..N_OUTPUTS {
                let want = (y[l] - yp[l] - lin[l]) * (1.0 / p.model.st[l]);
                assert_eq!(
                    p.tau[l][i].to_bits(),
                    want.to_bits(),
                    "step {k} row {i} output {l}"
                );
            }
        }
    }
}
