//! Proves the controller process's per-tick path allocates nothing of its own after
//! warm-up: the process's own ports take the newest state over iceoryx2, the process's
//! own per-tick body (`ControllerTick::on_state`: convert, run the DP observer and the ARMA station keeper
//! train → predict → optimise, time it) answers it, and the ports publish the command
//! and the timing sample — the same calls, in the same order, as
//! `controller::process::run`, with the pre-spin's rehearsal of the last step
//! (`ControllerTick::rehearse`) in every wait. Then the same for states the validator rejects (the
//! hold path). A counting
//! global allocator counts allocations made on this thread, separately for our code and
//! for the iceoryx2 calls.
//!
//! Measured fact about iceoryx2 0.10: `Publisher::loan_uninit` heap-allocates one small
//! shared-state object per loaned sample (`ChunkMutSharedState::new` creates an `Arc`),
//! so every send costs exactly one allocation inside the IPC library. Our code adds none;
//! the test pins both numbers so a regression on either side is caught.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use controller::arma::ArmaConfig;
use controller::process::ControllerPorts;
use controller::tick::ControllerTick;
use shared::ipc;
use shared::sample::state_flags;
use shared::service::Topic;
use shared::{CommandSample, Scenario, StateSample, VesselConfig};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static IPC_ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static IPC: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with allocations counted as the IPC library's.
fn ipc<T>(f: impl FnOnce() -> T) -> T {
    IPC.with(|c| c.set(true));
    let r = f();
    IPC.with(|c| c.set(false));
    r
}

fn count() {
    if IPC.try_with(Cell::get).unwrap_or(false) {
        IPC_ALLOCS.fetch_add(1, Ordering::Relaxed);
    } else {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn armed() -> bool {
    ARMED.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if armed() {
            count();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if armed() {
            count();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if armed() {
            count();
        }
        unsafe { System.alloc_zeroed(layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn state(k: u64) -> StateSample {
    let t = k as f64 * 0.834;
    StateSample {
        seq: k,
        t_sim: t,
        x: 7.7 * t * 0.01,
        y: 600.0 - 0.5 * t,
        psi: -0.2 + 0.1 * (0.01 * t).sin(),
        u: 7.7175 + 0.1 * (0.02 * t).sin(),
        v: 0.05 * (0.03 * t).sin(),
        r: 0.001 * (0.01 * t).cos(),
        rudder: 0.02 * (0.05 * t).sin(),
        thrust: 0.001 * (0.05 * t).cos(),
        flags: state_flags::SOURCE_SIM | state_flags::VALID,
        ..Default::default()
    }
}

/// A state the validator rejects (NaN position): the hold path.
fn bad_state(k: u64) -> StateSample {
    StateSample {
        x: f64::NAN,
        ..state(k)
    }
}

fn run_loop(steps: std::ops::Range<u64>, ctx: &mut Ctx, body: &mut ControllerTick<'_>) {
    run_loop_with(steps, ctx, body, state)
}

fn run_loop_with(
    steps: std::ops::Range<u64>,
    ctx: &mut Ctx,
    body: &mut ControllerTick<'_>,
    make: fn(u64) -> StateSample,
) {
    for k in steps {
        // The pre-spin's rehearsal of the last step, once per wait (`--pre-spin-us`).
        body.rehearse();
        // The plant's side of the exchange, not part of the controller's tick.
        let armed_before = ARMED.with(|a| a.replace(false));
        ipc::send(&ctx.state_pub, make(k)).expect("send state");
        ARMED.with(|a| a.set(armed_before));
        // The controller's tick, exactly as `controller::process::run` does it.
        let (s, _) = ipc(|| ctx.ports.newest_state());
        let s = s.expect("a state");
        let recv = shared::clock::monotonic_ns();
        let (cmd, timing) = body.on_state(&s, recv, ctx.wait_start);
        ipc(|| ctx.ports.publish(cmd, timing)).expect("publish");
        ctx.wait_start = shared::clock::monotonic_ns();
        let armed_before = ARMED.with(|a| a.replace(false));
        while let Ok(Some(_)) = ctx.cmd_sub.receive() {}
        ARMED.with(|a| a.set(armed_before));
    }
}

struct Ctx {
    state_pub: ipc::Pub<StateSample>,
    cmd_sub: ipc::Sub<CommandSample>,
    ports: ControllerPorts,
    wait_start: u64,
}

#[test]
fn the_per_tick_path_does_not_allocate_after_warm_up() {
    let inst = format!("t-noalloc-{}", std::process::id());
    let node = ipc::node("noalloc").expect("node");
    let sc = Scenario::builtin("dp-disturbed").expect("scenario");
    let vessel = VesselConfig::mariner();
    let mut ctx = Ctx {
        ports: ControllerPorts::open(&node, &inst).expect("controller ports"),
        state_pub: ipc::publisher(&node, &inst, Topic::State).expect("pub"),
        cmd_sub: ipc::subscriber(&node, &inst, Topic::Command, 16).expect("sub"),
        wait_start: 0,
    };
    // As the controller process builds it: the ARMA keeper behind the DP observer.
    let mut keeper = controller::cli::observed(
        controller::cli::build_arma(ArmaConfig::default(), &sc, &vessel).expect("arma"),
        &controller::observer::ObserverConfig::default(),
        controller::optimiser::ActuatorLimits::default(),
        &sc,
        &vessel,
    );
    let mut body = ControllerTick::new(&mut keeper, vessel.units(), None);
    // Warm-up: fills the predictor's window and touches every lazily set-up path.
    run_loop(0..60, &mut ctx, &mut body);
    ALLOCS.store(0, Ordering::SeqCst);
    IPC_ALLOCS.store(0, Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    let ticks = 500;
    run_loop(60..60 + ticks, &mut ctx, &mut body);
    // Every state passed validation: the measured path is the keeper's, not the hold.
    let r = *body.rejections();
    assert_eq!((r.accepted, r.rejected()), (60 + ticks, 0), "{r:?}");
    // The rejection path (validate, hold the last valid command) allocates nothing
    // either.
    let first_bad = 60 + ticks;
    run_loop_with(first_bad..first_bad + 20, &mut ctx, &mut body, bad_state);
    // A new source (the sequence starts again at 0): the keeper is reset and warms up
    // again, allocating nothing either.
    run_loop(0..60, &mut ctx, &mut body);
    ARMED.with(|a| a.set(false));
    assert_eq!(body.rejections().non_finite, 20);
    assert_eq!(body.rejections().seq_restarts, 1, "{:?}", body.rejections());
    assert_eq!(
        ALLOCS.load(Ordering::SeqCst),
        0,
        "allocations by our per-tick code"
    );
    let ipc_allocs = IPC_ALLOCS.load(Ordering::SeqCst);
    assert!(
        ipc_allocs <= 2 * (ticks + 80),
        "iceoryx2: {ipc_allocs} allocations for {} sends",
        2 * (ticks + 80)
    );
}
