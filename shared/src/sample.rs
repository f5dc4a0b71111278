//! The fixed-layout samples exchanged between processes over iceoryx2.
//!
//! Each is `#[repr(C)]`, holds no pointers, and carries an explicit iceoryx2 type name:
//! a layout version and a fingerprint of its fields' names, types and offsets computed
//! at compile time ([`crate::wire_type!`], see [`crate::fingerprint`]), so that binaries
//! built separately still match, and binaries built with a different layout — even a
//! same-size reorder or retype — are refused by iceoryx2 at connect instead of
//! misreading memory. SI units on the wire.
//! They derive serde so that the run log records them as they are (postcard, fields in
//! declaration order: a field change is a run-log format change).

use serde::{Deserialize, Serialize};

/// Bit flags of [`StateSample::flags`].
pub mod state_flags {
    /// The state comes from the simulated plant.
    pub const SOURCE_SIM: u32 = 1 << 0;
    /// The state comes from the NMEA sensor bridge.
    pub const SOURCE_BRIDGE: u32 = 1 << 1;
    /// All fields are valid.
    pub const VALID: u32 = 1 << 2;
    /// Some inputs are missing or estimated.
    pub const DEGRADED: u32 = 1 << 3;
    /// The plant applies its safe command (too many consecutive deadline misses).
    pub const SAFE_MODE: u32 = 1 << 4;
    /// At least one input is older than its freshness limit.
    pub const STALE: u32 = 1 << 5;
    /// The command for the previous tick arrived in time.
    pub const LAST_COMMAND_IN_TIME: u32 = 1 << 6;
    /// The plant is about to stop; this is the last state of the run.
    pub const FINAL: u32 = 1 << 7;
}

/// Bits of [`StateSample::missing`] and [`StateSample::held`]: the measured quantities.
///
/// A quantity is *measured this tick* iff its bit is in neither mask. A bit in `missing`
/// means the state's value field for it holds no reading at all (the instrument is
/// absent, or has not reported yet): the field is 0 and must never be read. A bit in
/// `held` means the field holds the latest reading, which is older than this tick (its
/// age is in the matching `age_*_s` field).
pub mod quantity {
    /// Ground position x, y (a position reference: GNSS).
    pub const POSITION: u32 = 1 << 0;
    /// Heading ψ (gyro compass).
    pub const HEADING: u32 = 1 << 1;
    /// Yaw rate r (rate-of-turn sensor).
    pub const YAW_RATE: u32 = 1 << 2;
    /// Surge speed through the water u (speed log, longitudinal).
    pub const SURGE: u32 = 1 << 3;
    /// Sway speed through the water v (speed log, transverse).
    pub const SWAY: u32 = 1 << 4;
    /// Every quantity.
    pub const ALL: u32 = POSITION | HEADING | YAW_RATE | SURGE | SWAY;

    /// Bits of the six outputs `(x, y, ψ, u, v, r)`, in that order.
    pub const OF_OUTPUT: [u32; 6] = [POSITION, POSITION, HEADING, SURGE, SWAY, YAW_RATE];

    /// Short names of the set bits, for reports (`position`, `heading`, `yaw_rate`,
    /// `surge`, `sway`).
    pub fn names(mask: u32) -> impl Iterator<Item = &'static str> {
        [
            (POSITION, "position"),
            (HEADING, "heading"),
            (YAW_RATE, "yaw_rate"),
            (SURGE, "surge"),
            (SWAY, "sway"),
        ]
        .into_iter()
        .filter(move |(b, _)| mask & b != 0)
        .map(|(_, n)| n)
    }
}

/// Where the ages of a state's readings are measured from, [`StateSample::time_source`].
pub mod time_source {
    /// The simulated clock of the plant (readings stamped with their time of validity).
    pub const SIMULATED: u32 = 0;
    /// An IEC 61162-450 TAG block's `c:` time.
    pub const TAG_BLOCK: u32 = 1;
    /// The sentences' own UTC (with the date from RMC/ZDA).
    pub const SENTENCE_UTC: u32 = 2;
    /// The bridge's receive time (the instruments stamped nothing usable).
    pub const RECEIVE: u32 = 3;
}

/// Vessel state published by the plant (or the sensor bridge) every tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct StateSample {
    /// Tick number k.
    pub seq: u64,
    /// Simulated time (s).
    pub t_sim: f64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub t_pub_ns: u64,
    /// Ground position along the scenario's x axis (m).
    pub x: f64,
    /// Ground position along the scenario's y axis, to starboard (m).
    pub y: f64,
    /// Heading ψ (rad), positive clockwise from +x.
    pub psi: f64,
    /// Surge speed through the water (m/s).
    pub u: f64,
    /// Sway speed through the water (m/s), positive to starboard.
    pub v: f64,
    /// Yaw rate (rad/s), positive turning to starboard.
    pub r: f64,
    /// Rudder angle actually applied at `t_sim` (rad), positive = starboard turn.
    pub rudder: f64,
    /// Thrust increase actually applied at `t_sim` (non-dimensional X°).
    pub thrust: f64,
    /// Lateness of the plant's wake-up for this tick (ns): now − due.
    pub wake_late_ns: u64,
    /// Consecutive deadline misses up to and including the previous tick.
    pub consecutive_misses: u32,
    /// Bit set of [`state_flags`].
    pub flags: u32,
    /// Bit set of [`quantity`]: quantities with no reading at all (field is 0, never
    /// read it).
    pub missing: u32,
    /// Bit set of [`quantity`]: quantities whose field holds an earlier reading (no new
    /// one this tick).
    pub held: u32,
    /// Age of the latest position reading at `t_sim`, in the source's time (s); 0 when
    /// measured exactly this tick, meaningless when missing.
    pub age_position_s: f32,
    /// Age of the latest heading reading (s), as `age_position_s`.
    pub age_heading_s: f32,
    /// Age of the latest yaw-rate reading (s), as `age_position_s`.
    pub age_yaw_rate_s: f32,
    /// Age of the latest speed-log reading (s), as `age_position_s`.
    pub age_speed_s: f32,
    /// The position reference's fix quality, as GGA's field 6 (0 no fix, 1 GNSS,
    /// 2 differential, 4 RTK fixed, 5 RTK float, 6 dead reckoning, …); 0 also when the
    /// source states none.
    pub gnss_quality: u32,
    /// Satellites used in the latest fix (0 when not stated).
    pub gnss_satellites: u32,
    /// Horizontal dilution of precision of the latest fix (0 when not stated).
    pub gnss_hdop: f32,
    /// One of [`time_source`]: the clock the ages are measured in.
    pub time_source: u32,
}

impl StateSample {
    /// Whether quantity `q` (one of [`quantity`]) has a reading in this state.
    pub fn has(&self, q: u32) -> bool {
        self.missing & q == 0
    }

    /// Whether quantity `q` was measured this tick (a reading newer than the last tick).
    pub fn measured(&self, q: u32) -> bool {
        (self.missing | self.held) & q == 0
    }
}

crate::wire_type!(StateSample, "dp::StateSample/v2", {
    seq: u64,
    t_sim: f64,
    t_pub_ns: u64,
    x: f64,
    y: f64,
    psi: f64,
    u: f64,
    v: f64,
    r: f64,
    rudder: f64,
    thrust: f64,
    wake_late_ns: u64,
    consecutive_misses: u32,
    flags: u32,
    missing: u32,
    held: u32,
    age_position_s: f32,
    age_heading_s: f32,
    age_yaw_rate_s: f32,
    age_speed_s: f32,
    gnss_quality: u32,
    gnss_satellites: u32,
    gnss_hdop: f32,
    time_source: u32,
});

/// Controller modes of [`CommandSample::mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// The controller is filling its training window; it asks to hold.
    WarmingUp = 0,
    /// Normal automatic control.
    Auto = 1,
    /// Hold the last command (e.g. the state was rejected).
    Hold = 2,
    /// Apply the safe command.
    Safe = 3,
}

impl Mode {
    /// Decodes a wire value; unknown values are `None`.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(Mode::WarmingUp),
            1 => Some(Mode::Auto),
            2 => Some(Mode::Hold),
            3 => Some(Mode::Safe),
            _ => None,
        }
    }
}

/// Command published by the controller in answer to one [`StateSample`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct CommandSample {
    /// `seq` of the state this command answers.
    pub seq: u64,
    /// The state's publication time (ns, CLOCK_MONOTONIC), copied from the state.
    pub t_state_pub_ns: u64,
    /// When the controller received the state (ns).
    pub t_state_recv_ns: u64,
    /// When the controller published this command (ns).
    pub t_cmd_pub_ns: u64,
    /// Rudder order (rad), positive = starboard turn.
    pub rudder: f64,
    /// Thrust-increase order (non-dimensional X°).
    pub thrust: f64,
    /// [`Mode`] as `u32`.
    pub mode: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

crate::wire_type!(CommandSample, "dp::CommandSample/v1", {
    seq: u64,
    t_state_pub_ns: u64,
    t_state_recv_ns: u64,
    t_cmd_pub_ns: u64,
    rudder: f64,
    thrust: f64,
    mode: u32,
    reserved: u32,
});

/// Outcome of one plant tick, [`TickSample::outcome`].
pub mod outcome {
    /// The matching command arrived before the deadline and was applied.
    pub const IN_TIME: u32 = 0;
    /// No matching command by the deadline: the last command was held (deadline miss).
    pub const MISSED_HOLD: u32 = 1;
    /// Missed, and too many consecutive misses: the safe command was applied.
    pub const MISSED_SAFE: u32 = 2;
}

/// The plant's own record of one tick (plant → logger), published after the tick.
///
/// Together with the [`CommandSample`] and [`TimingSample`] of the same `seq`, it lets
/// the report attribute every deadline miss to its cause.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct TickSample {
    /// Tick number k.
    pub seq: u64,
    /// When the tick was due (ns, CLOCK_MONOTONIC); 0 in lock-step mode.
    pub due_ns: u64,
    /// When the plant woke for it (ns).
    pub wake_ns: u64,
    /// When the state was published (ns).
    pub state_pub_ns: u64,
    /// The deadline for the command (ns, absolute).
    pub deadline_ns: u64,
    /// When the matching command was received (ns) during this tick's wait, in time or
    /// after the deadline; 0 if it was not received while the plant waited for it (a
    /// later receipt is in a later tick's `late_seq`/`late_recv_ns`). The command was in
    /// time iff `0 < cmd_recv_ns ≤ deadline_ns`.
    pub cmd_recv_ns: u64,
    /// When the plant stopped waiting for the command (ns): its receipt, or the wake-up
    /// after the deadline. `wait_end_ns − deadline_ns` of a miss is the wait's overshoot.
    pub wait_end_ns: u64,
    /// Index of the scheduled period this tick ran in (due = t0 + period·P). Equal to
    /// `seq` until periods are skipped; 0 in lock-step mode.
    pub period: u64,
    /// Scheduled periods skipped immediately before this tick (an overrun or a stall):
    /// periods `period − skipped_before .. period` ran no tick and are deadline misses.
    pub skipped_before: u64,
    /// Rudder applied for the step after this tick (rad).
    pub rudder: f64,
    /// Thrust applied for the step after this tick (X°).
    pub thrust: f64,
    /// One of [`outcome`].
    pub outcome: u32,
    /// Late commands (for earlier ticks, or this tick's after its deadline) received and
    /// dropped while waiting.
    pub late_dropped: u32,
    /// The seq of the newest command for an earlier tick received during this tick's
    /// wait (valid iff `late_recv_ns != 0`): a late command matched to its own tick.
    pub late_seq: u64,
    /// When that late command was received (ns); 0 if none was.
    pub late_recv_ns: u64,
}

crate::wire_type!(TickSample, "dp::TickSample/v3", {
    seq: u64,
    due_ns: u64,
    wake_ns: u64,
    state_pub_ns: u64,
    deadline_ns: u64,
    cmd_recv_ns: u64,
    wait_end_ns: u64,
    period: u64,
    skipped_before: u64,
    rudder: f64,
    thrust: f64,
    outcome: u32,
    late_dropped: u32,
    late_seq: u64,
    late_recv_ns: u64,
});

/// Why a controller step did not produce a fresh optimised command.
pub mod rejection {
    /// No rejection.
    pub const NONE: u32 = 0;
    /// The state contained NaN or ±inf (or, from a station keeper's own checks, a value
    /// out of its range).
    pub const NON_FINITE: u32 = 1;
    /// The state jumped implausibly from the previous one.
    pub const IMPLAUSIBLE_JUMP: u32 = 2;
    /// The state arrived out of sequence.
    pub const OUT_OF_SEQUENCE: u32 = 3;
    /// Training failed (e.g. a singular system).
    pub const TRAINING_FAILED: u32 = 4;
    /// A finite value beyond its physical range (speed, yaw rate, heading, position,
    /// applied rudder or thrust).
    pub const OUT_OF_RANGE: u32 = 5;
    /// The source did not flag the state `VALID`.
    pub const NOT_VALID: u32 = 6;
    /// The source flagged the state `DEGRADED` (inputs missing or estimated).
    pub const DEGRADED: u32 = 7;
    /// The source flagged the state `STALE` (an input older than its freshness limit).
    pub const STALE: u32 = 8;
    /// The position or heading reference has been lost longer than the observer may
    /// dead-reckon (its `dead_reckoning_limit_s`): the controller commands the safe
    /// orders (rudder amidships, no thrust increase, within the rate limits) until a
    /// reference returns.
    pub const REFERENCE_LOST: u32 = 9;

    /// Every code, in order.
    pub const ALL: [u32; 10] = [
        NONE,
        NON_FINITE,
        IMPLAUSIBLE_JUMP,
        OUT_OF_SEQUENCE,
        TRAINING_FAILED,
        OUT_OF_RANGE,
        NOT_VALID,
        DEGRADED,
        STALE,
        REFERENCE_LOST,
    ];

    /// A short snake_case name of a code for reports (`"unknown"` for codes not listed).
    pub fn name(code: u32) -> &'static str {
        match code {
            NONE => "none",
            NON_FINITE => "non_finite",
            IMPLAUSIBLE_JUMP => "implausible_jump",
            OUT_OF_SEQUENCE => "out_of_sequence",
            TRAINING_FAILED => "training_failed",
            OUT_OF_RANGE => "out_of_range",
            NOT_VALID => "not_valid",
            DEGRADED => "degraded",
            STALE => "stale",
            REFERENCE_LOST => "reference_lost",
            _ => "unknown",
        }
    }
}

/// Per-step timing of the controller's core, published after each command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct TimingSample {
    /// `seq` of the state this step answered.
    pub seq: u64,
    /// Wall time spent training (ns).
    pub train_ns: u64,
    /// Wall time spent in predictions (ns).
    pub predict_ns: u64,
    /// Wall time spent optimising (ns), predictions inside it included.
    pub optimise_ns: u64,
    /// Wall time of the whole core (ns): validation, observer, train → predict →
    /// optimise, from the core's own start to its end. The receipt's preemption-evidence
    /// reads and the CPU clock read before the core are outside it (they are in the
    /// state→command latency, `t_cmd_pub_ns − t_state_recv_ns`).
    pub core_ns: u64,
    /// Thread CPU time of the whole core (ns); far below `core_ns` means preemption.
    pub core_cpu_ns: u64,
    /// When the controller began waiting for the state this step answered (ns): the end
    /// of its previous step. At or before the state's publication means the controller
    /// was idle and waiting when the state was sent.
    pub wait_start_ns: u64,
    /// Optimiser iterations (or candidates evaluated).
    pub optimiser_iterations: u32,
    /// One of [`rejection`].
    pub rejection: u32,
    /// Run-queue delay of the controller thread during the step, from the state's
    /// receipt to the end of the core (ns, `/proc/thread-self/schedstat`): time it was
    /// runnable but not running.
    pub core_run_delay_ns: u64,
    /// Run-queue delay during the wait for this state, from the end of the previous step
    /// to the receipt (ns): the part of the state's delivery the thread spent woken but
    /// not yet run.
    pub wait_run_delay_ns: u64,
    /// Involuntary context switches during the step (`getrusage(RUSAGE_THREAD)`).
    pub core_invol_switches: u32,
    /// Voluntary context switches during the step: the core never blocks, so one means
    /// the thread was stopped (SIGSTOP) or blocked (a page fault on I/O).
    pub core_vol_switches: u32,
    /// Voluntary context switches during the wait beyond one per blocking wait call: the
    /// thread was stopped or blocked while it waited, not just waiting for the event.
    pub wait_extra_switches: u32,
    /// Which of these counters were measured: bit 0 the run-queue delays, bit 1 the
    /// switch counts (0: not measured, e.g. an older controller).
    pub evidence: u32,
}

crate::wire_type!(TimingSample, "dp::TimingSample/v3", {
    seq: u64,
    train_ns: u64,
    predict_ns: u64,
    optimise_ns: u64,
    core_ns: u64,
    core_cpu_ns: u64,
    wait_start_ns: u64,
    optimiser_iterations: u32,
    rejection: u32,
    core_run_delay_ns: u64,
    wait_run_delay_ns: u64,
    core_invol_switches: u32,
    core_vol_switches: u32,
    wait_extra_switches: u32,
    evidence: u32,
});

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    /// A layout change must be a conscious act: bump the `/vN` type name and this test.
    #[test]
    fn sample_layouts_are_fixed() {
        assert_eq!(size_of::<StateSample>(), 144);
        assert_eq!(align_of::<StateSample>(), 8);
        assert_eq!(size_of::<CommandSample>(), 56);
        assert_eq!(align_of::<CommandSample>(), 8);
        assert_eq!(size_of::<TimingSample>(), 96);
        assert_eq!(align_of::<TimingSample>(), 8);
        assert_eq!(size_of::<TickSample>(), 112);
        assert_eq!(align_of::<TickSample>(), 8);
    }

    /// Catches a type name that lost its layout version or its fingerprint, a
    /// fingerprint that is not the one computed from the struct, and two samples that
    /// share a fingerprint.
    #[test]
    fn type_names_carry_a_layout_version_and_fingerprint() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: type_name only returns the const string built by `wire_type!`.
        let names = unsafe {
            [
                <StateSample as ZeroCopySend>::type_name(),
                <CommandSample as ZeroCopySend>::type_name(),
                <TimingSample as ZeroCopySend>::type_name(),
                <TickSample as ZeroCopySend>::type_name(),
            ]
        };
        let expected = [
            ("dp::StateSample/v2", StateSample::LAYOUT_FINGERPRINT),
            ("dp::CommandSample/v1", CommandSample::LAYOUT_FINGERPRINT),
            ("dp::TimingSample/v3", TimingSample::LAYOUT_FINGERPRINT),
            ("dp::TickSample/v3", TickSample::LAYOUT_FINGERPRINT),
        ];
        for (name, (base, fp)) in names.iter().zip(expected) {
            assert_eq!(*name, format!("{base}#{fp:016x}"));
        }
        let mut fps: Vec<u64> = expected.iter().map(|e| e.1).collect();
        fps.sort_unstable();
        fps.dedup();
        assert_eq!(fps.len(), 4);
    }

    #[test]
    fn mode_round_trips_and_rejects_unknown_values() {
        for m in [Mode::WarmingUp, Mode::Auto, Mode::Hold, Mode::Safe] {
            assert_eq!(Mode::from_wire(m as u32), Some(m));
        }
        assert_eq!(Mode::from_wire(99), None);
    }
}
