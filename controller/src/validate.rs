//! Validation of every received state before the station keeper sees it.
//!
//! A state is rejected, with one cause, when (checked in this order):
//!
//! 1. its `seq` is not newer than the newest `seq` seen ([`rejection::OUT_OF_SEQUENCE`]:
//!    a repeated or an out-of-order sample);
//! 2. the source did not flag it `VALID` ([`rejection::NOT_VALID`]), or flagged it
//!    `DEGRADED` ([`rejection::DEGRADED`]) or `STALE` ([`rejection::STALE`]);
//! 3. a field is NaN or ±inf ([`rejection::NON_FINITE`]);
//! 4. a finite field is beyond its physical range ([`rejection::OUT_OF_RANGE`]): surge or
//!    sway speed, yaw rate, heading, position, the applied rudder or thrust;
//! 5. its position (or heading) moved further from the last accepted state than the
//!    ship can move in the ticks between them ([`rejection::IMPLAUSIBLE_JUMP`]).
//!
//! The caller ([`crate::tick::ControllerTick`]) never hands a rejected state to the
//! station keeper (so it is never trained on) and holds the last valid command instead.
//! Each cause has its own counter ([`Counts`]).
//!
//! Two rules let the validator recover from a change that is real rather than a fault:
//! after [`Limits::seq_restart_after`] consecutive out-of-sequence states whose own
//! `seq`s increase, the sequence is taken to have restarted (a new plant or bridge) and
//! the jump reference is dropped; after [`Limits::jump_accept_after`] consecutive jump
//! rejections the new position is taken to be real (e.g. a re-datumed position
//! reference) and accepted. Both are counted.
//!
//! Everything here is plain arithmetic on the stack: no allocation, no I/O.

use serde::{Deserialize, Serialize};
use shared::config::{check_range, ConfigError};
use shared::sample::{quantity, rejection, state_flags};
use shared::{StateSample, Units};

/// Plausibility limits of incoming states (SI units, as on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest accepted `|u|` and `|v|` (m/s).
    pub max_speed_mps: f64,
    /// Largest accepted `|r|` (rad/s).
    pub max_yaw_rate_rps: f64,
    /// Largest accepted `|ψ|` (rad). The heading is continuous (neither the plant nor the
    /// sensor bridge wraps it; the predictor unwraps and centres each window and the
    /// cost wraps the heading error), so this only catches a broken source: 100 turns.
    pub max_heading_rad: f64,
    /// Largest accepted `|x|` and `|y|` (m) about the scenario's origin or the datum.
    pub max_position_m: f64,
    /// Largest accepted `|rudder|` applied (rad).
    pub max_rudder_rad: f64,
    /// Largest accepted `|thrust|` applied (non-dimensional X°).
    pub max_thrust: f64,
    /// Largest accepted horizontal move (m) per tick since the last accepted state.
    pub max_jump_m: f64,
    /// Largest accepted heading change (rad) per tick since the last accepted state.
    pub max_heading_jump_rad: f64,
    /// Consecutive jump rejections after which the new position is accepted as real.
    pub jump_accept_after: u32,
    /// Consecutive increasing out-of-sequence states after which the sequence is taken
    /// to have restarted.
    pub seq_restart_after: u32,
}

/// Mariner service speed (m/s) and length (m), for [`Limits::default`].
const MARINER: (f64, f64) = (7.7175, 160.93);

impl Default for Limits {
    /// The limits for the Mariner at the default step ([`shared::config::DEFAULT_DT_ND`]).
    fn default() -> Self {
        Self::for_vessel(
            Units::new(MARINER.1, MARINER.0),
            shared::config::DEFAULT_DT_ND,
        )
    }
}

impl Limits {
    /// Limits derived from the vessel's service speed `U0` and length `L`, for a tick of
    /// `dt_nd` (non-dimensional time): speeds up to 2·U0, yaw rate up to 2·U0/L (twice a
    /// hard-over turn), heading within ±100 turns (a vessel on the bridge may have turned
    /// many times since it started), positions within ±1000 km, rudder within
    /// ±90°, thrust within ±10, and per tick a move of at most twice what 2·U0 covers
    /// plus 1 m, a heading change of at most twice what the largest yaw rate turns plus
    /// 0.05 rad. A jump is accepted as real after 20 ticks, a sequence restart after 3.
    pub fn for_vessel(units: Units, dt_nd: f64) -> Self {
        let dt_s = units.time_to_si(dt_nd).abs();
        let dt_s = if dt_s.is_finite() { dt_s } else { 0.0 };
        let max_speed = 2.0 * units.speed_to_si(1.0);
        let max_r = units.yaw_rate_to_si(2.0);
        Self {
            max_speed_mps: max_speed,
            max_yaw_rate_rps: max_r,
            max_heading_rad: 200.0 * std::f64::consts::PI,
            max_position_m: 1.0e6,
            max_rudder_rad: std::f64::consts::FRAC_PI_2,
            max_thrust: 10.0,
            max_jump_m: 2.0 * max_speed * dt_s + 1.0,
            max_heading_jump_rad: 2.0 * max_r * dt_s + 0.05,
            jump_accept_after: 20,
            seq_restart_after: 3,
        }
    }

    /// Reads a TOML file of limits (any subset of the keys) over `base`, then checks them.
    pub fn load(path: &std::path::Path, base: Limits) -> Result<Limits, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), base)
    }

    /// Parses TOML limits (any subset of the keys) over `base`, then checks them;
    /// `origin` names the text in errors.
    pub fn parse(text: &str, origin: &str, base: Limits) -> Result<Limits, ConfigError> {
        let parse = |e: &toml::de::Error| shared::config::parse_error(text, origin, e);
        // Parsed once as `Limits` for the schema (unknown keys and wrong types named with
        // their line), then as a table so that only the keys present override `base`.
        let _: Limits = toml::from_str(text).map_err(|e| parse(&e))?;
        let over: toml::Table = toml::from_str(text).map_err(|e| parse(&e))?;
        let mut merged = toml::Table::try_from(base).map_err(|e| ConfigError::Invalid {
            field: "limits".into(),
            reason: e.to_string(),
        })?;
        merged.extend(over);
        let limits: Limits = merged.try_into().map_err(|e| parse(&e))?;
        limits.validate()?;
        Ok(limits)
    }

    /// Checks every limit, naming the field and its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("max_speed_mps", self.max_speed_mps, 0.0, 1.0e3, true)?;
        check_range("max_yaw_rate_rps", self.max_yaw_rate_rps, 0.0, 100.0, true)?;
        check_range("max_heading_rad", self.max_heading_rad, 0.0, 1.0e5, true)?;
        check_range("max_position_m", self.max_position_m, 0.0, 1.0e8, true)?;
        check_range("max_rudder_rad", self.max_rudder_rad, 0.0, 10.0, true)?;
        check_range("max_thrust", self.max_thrust, 0.0, 1.0e3, true)?;
        check_range("max_jump_m", self.max_jump_m, 0.0, 1.0e6, true)?;
        check_range(
            "max_heading_jump_rad",
            self.max_heading_jump_rad,
            0.0,
            100.0,
            true,
        )?;
        check_range(
            "jump_accept_after",
            f64::from(self.jump_accept_after),
            1.0,
            1.0e6,
            false,
        )?;
        check_range(
            "seq_restart_after",
            f64::from(self.seq_restart_after),
            1.0,
            1.0e6,
            false,
        )?;
        Ok(())
    }
}

/// How many states each cause rejected, and the two recoveries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// States accepted.
    pub accepted: u64,
    /// Repeated or out-of-order `seq`.
    pub out_of_sequence: u64,
    /// Not flagged `VALID`.
    pub not_valid: u64,
    /// Flagged `DEGRADED`.
    pub degraded: u64,
    /// Flagged `STALE`.
    pub stale: u64,
    /// NaN or ±inf.
    pub non_finite: u64,
    /// Beyond a physical range.
    pub out_of_range: u64,
    /// Implausible jump.
    pub implausible_jump: u64,
    /// Jumps accepted as real after a persistent run of jump rejections.
    pub jumps_accepted: u64,
    /// Sequence restarts accepted (a new source).
    pub seq_restarts: u64,
}

impl Counts {
    /// All rejections.
    pub fn rejected(&self) -> u64 {
        self.out_of_sequence
            + self.not_valid
            + self.degraded
            + self.stale
            + self.non_finite
            + self.out_of_range
            + self.implausible_jump
    }

    /// The count of one [`rejection`] code (0 for codes the validator never produces).
    pub fn of(&self, code: u32) -> u64 {
        match code {
            rejection::OUT_OF_SEQUENCE => self.out_of_sequence,
            rejection::NOT_VALID => self.not_valid,
            rejection::DEGRADED => self.degraded,
            rejection::STALE => self.stale,
            rejection::NON_FINITE => self.non_finite,
            rejection::OUT_OF_RANGE => self.out_of_range,
            rejection::IMPLAUSIBLE_JUMP => self.implausible_jump,
            _ => 0,
        }
    }

    fn count(&mut self, code: u32) {
        let c = match code {
            rejection::OUT_OF_SEQUENCE => &mut self.out_of_sequence,
            rejection::NOT_VALID => &mut self.not_valid,
            rejection::DEGRADED => &mut self.degraded,
            rejection::STALE => &mut self.stale,
            rejection::NON_FINITE => &mut self.non_finite,
            rejection::OUT_OF_RANGE => &mut self.out_of_range,
            _ => &mut self.implausible_jump,
        };
        *c += 1;
    }
}

/// The reference a new state is compared with: the last accepted one.
#[derive(Debug, Clone, Copy)]
struct Reference {
    seq: u64,
    x: f64,
    y: f64,
    psi: f64,
}

/// The validator: limits, the newest `seq` seen, the last accepted state, the counters.
#[derive(Debug, Clone)]
pub struct Validator {
    limits: Limits,
    newest_seq: Option<u64>,
    /// Run of out-of-sequence states whose own `seq`s increase: (length, last seq).
    seq_streak: (u32, u64),
    reference: Option<Reference>,
    jump_streak: u32,
    counts: Counts,
}

impl Validator {
    /// A validator with `limits` that has seen nothing yet.
    pub fn new(limits: Limits) -> Self {
        Self {
            limits,
            newest_seq: None,
            seq_streak: (0, 0),
            reference: None,
            jump_streak: 0,
            counts: Counts::default(),
        }
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The counters so far.
    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// Checks `s`: `Ok(())` to accept it, or the [`rejection`] code of its cause (counted).
    pub fn check(&mut self, s: &StateSample) -> Result<(), u32> {
        let r = self.classify(s);
        match r {
            Ok(()) => {
                self.counts.accepted += 1;
                self.jump_streak = 0;
                self.reference = Some(Reference {
                    seq: s.seq,
                    x: s.x,
                    y: s.y,
                    psi: s.psi,
                });
            }
            Err(code) => self.counts.count(code),
        }
        r
    }

    fn classify(&mut self, s: &StateSample) -> Result<(), u32> {
        self.check_seq(s.seq)?;
        let f = s.flags;
        if f & state_flags::VALID == 0 {
            return Err(rejection::NOT_VALID);
        }
        // The per-quantity contract: a state that says what it lacks (`missing`) or
        // holds (`held`, with ages) goes to the observer, which estimates the rest and
        // dead-reckons up to its limit. Position and heading it cannot do without.
        // DEGRADED means an input is suspect beyond what the masks say (frozen,
        // estimated by the source): rejected. STALE is rejected unless the masks say
        // which readings are old (then the observer judges their ages).
        if !s.has(quantity::POSITION) || !s.has(quantity::HEADING) {
            return Err(rejection::DEGRADED);
        }
        if f & state_flags::DEGRADED != 0 {
            return Err(rejection::DEGRADED);
        }
        if f & state_flags::STALE != 0 && s.held == 0 {
            return Err(rejection::STALE);
        }
        let values = [s.t_sim, s.x, s.y, s.psi, s.u, s.v, s.r, s.rudder, s.thrust];
        if !values.iter().all(|v| v.is_finite()) {
            return Err(rejection::NON_FINITE);
        }
        let l = &self.limits;
        let in_range = s.u.abs() <= l.max_speed_mps
            && s.v.abs() <= l.max_speed_mps
            && s.r.abs() <= l.max_yaw_rate_rps
            && s.psi.abs() <= l.max_heading_rad
            && s.x.abs() <= l.max_position_m
            && s.y.abs() <= l.max_position_m
            && s.rudder.abs() <= l.max_rudder_rad
            && s.thrust.abs() <= l.max_thrust;
        if !in_range {
            return Err(rejection::OUT_OF_RANGE);
        }
        self.check_jump(s)
    }

    /// Out of sequence unless newer than every `seq` seen; a persistent increasing run
    /// of older `seq`s is a restarted source and is accepted.
    fn check_seq(&mut self, seq: u64) -> Result<(), u32> {
        let Some(newest) = self.newest_seq else {
            self.newest_seq = Some(seq);
            return Ok(());
        };
        if seq > newest {
            self.newest_seq = Some(seq);
            self.seq_streak = (0, 0);
            return Ok(());
        }
        let (n, last) = self.seq_streak;
        let n = if n > 0 && seq > last { n + 1 } else { 1 };
        if n > self.limits.seq_restart_after {
            self.counts.seq_restarts += 1;
            self.newest_seq = Some(seq);
            self.seq_streak = (0, 0);
            self.reference = None;
            return Ok(());
        }
        self.seq_streak = (n, seq);
        Err(rejection::OUT_OF_SEQUENCE)
    }

    /// A jump unless the position and heading moved at most the per-tick limits times
    /// the ticks since the last accepted state.
    fn check_jump(&mut self, s: &StateSample) -> Result<(), u32> {
        let Some(r) = self.reference else {
            return Ok(());
        };
        let ticks = s.seq.saturating_sub(r.seq).max(1) as f64;
        let moved = (s.x - r.x).hypot(s.y - r.y);
        let turned = wrap_pi(s.psi - r.psi).abs();
        let l = &self.limits;
        if moved <= l.max_jump_m * ticks && turned <= l.max_heading_jump_rad * ticks {
            return Ok(());
        }
        self.jump_streak += 1;
        if self.jump_streak >= l.jump_accept_after {
            self.counts.jumps_accepted += 1;
            return Ok(());
        }
        Err(rejection::IMPLAUSIBLE_JUMP)
    }
}

/// `a` wrapped into [−π, π].
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w.is_finite() {
        w
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(seq: u64) -> StateSample {
        StateSample {
            seq,
            t_sim: seq as f64 * 0.8,
            x: 1.0 + seq as f64 * 0.1,
            y: -2.0,
            psi: 0.1,
            u: 7.7,
            v: 0.1,
            r: 0.001,
            rudder: 0.05,
            thrust: 0.0,
            flags: state_flags::SOURCE_SIM | state_flags::VALID,
            ..StateSample::default()
        }
    }

    fn fed(n: u64) -> Validator {
        let mut v = Validator::new(Limits::default());
        for k in 0..n {
            assert_eq!(v.check(&good(k)), Ok(()), "seq {k}");
        }
        v
    }

    /// Catches a validator that lets NaN or ±inf through in any field the controller
    /// reads, or counts it under another cause.
    #[test]
    fn nan_and_inf_in_any_field_are_non_finite() {
        let fields: [fn(&mut StateSample) -> &mut f64; 9] = [
            |s| &mut s.t_sim,
            |s| &mut s.x,
            |s| &mut s.y,
            |s| &mut s.psi,
            |s| &mut s.u,
            |s| &mut s.v,
            |s| &mut s.r,
            |s| &mut s.rudder,
            |s| &mut s.thrust,
        ];
        let mut v = fed(1);
        let mut seq = 1;
        for f in fields {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut s = good(seq);
                *f(&mut s) = bad;
                assert_eq!(v.check(&s), Err(rejection::NON_FINITE), "{s:?}");
                seq += 1;
            }
        }
        assert_eq!(v.counts().non_finite, 27);
        assert_eq!(v.counts().rejected(), 27);
    }

    /// Catches a missing range check on speed, yaw rate, heading (±100 turns), position
    /// or the applied command, and a limit applied to the wrong sign.
    #[test]
    fn values_beyond_physics_are_out_of_range() {
        let l = Limits::default();
        let mut v = fed(1);
        type Case = (&'static str, fn(&mut StateSample, &Limits));
        let cases: [Case; 9] = [
            ("u", |s, l| s.u = 1.01 * l.max_speed_mps),
            ("-u", |s, l| s.u = -1.01 * l.max_speed_mps),
            ("v", |s, l| s.v = -1.01 * l.max_speed_mps),
            ("r", |s, l| s.r = 1.01 * l.max_yaw_rate_rps),
            ("psi", |s, l| s.psi = l.max_heading_rad + 0.01),
            ("-psi", |s, l| s.psi = -l.max_heading_rad - 0.01),
            ("x", |s, l| s.x = 1.01 * l.max_position_m),
            ("rudder", |s, l| s.rudder = -1.01 * l.max_rudder_rad),
            ("thrust", |s, l| s.thrust = 1.01 * l.max_thrust),
        ];
        for (i, (name, f)) in cases.iter().enumerate() {
            let mut s = good(1 + i as u64);
            f(&mut s, &l);
            assert_eq!(v.check(&s), Err(rejection::OUT_OF_RANGE), "{name}");
        }
        assert_eq!(v.counts().out_of_range, 9);
        // Just inside every limit is accepted.
        let mut s = good(20);
        s.u = l.max_speed_mps;
        // The same heading 99 turns to port: inside the range, and no jump modulo 2π.
        s.psi -= 99.0 * std::f64::consts::TAU;
        s.x = 1.0;
        assert_eq!(v.check(&s), Ok(()));
    }

    /// Catches a heading range that refuses a vessel which has turned more than once
    /// since its source started (a continuous ψ of a few turns, as the sensor bridge
    /// publishes after a ship has circled): 3 turns and 0.1 rad is accepted, and the
    /// heading keeps being compared modulo 2π for jumps.
    #[test]
    fn a_heading_several_turns_round_is_accepted() {
        let mut v = fed(3);
        let mut s = good(3);
        s.psi += 3.0 * std::f64::consts::TAU;
        assert_eq!(v.check(&s), Ok(()));
        let mut s = good(4);
        s.psi += 3.0 * std::f64::consts::TAU + 1.5;
        assert_eq!(v.check(&s), Err(rejection::IMPLAUSIBLE_JUMP));
    }

    /// Catches a jump check that is missing, that ignores the ticks elapsed (a good
    /// state after a gap would be rejected), or that ignores heading.
    #[test]
    fn an_implausible_jump_is_rejected_and_scaled_by_the_ticks_elapsed() {
        let l = Limits::default();
        let mut v = fed(5);
        let mut s = good(5);
        s.x += 1.5 * l.max_jump_m;
        assert_eq!(v.check(&s), Err(rejection::IMPLAUSIBLE_JUMP));
        let mut s = good(6);
        s.psi += 2.5 * l.max_heading_jump_rad; // two ticks after seq 4
        assert_eq!(v.check(&s), Err(rejection::IMPLAUSIBLE_JUMP));
        // Three ticks after the last accepted state (seq 4), 1.5 × the per-tick limit is fine.
        let mut s = good(7);
        s.x = good(4).x + 1.5 * l.max_jump_m;
        assert_eq!(v.check(&s), Ok(()));
        // Heading compared modulo 2π: −π+ε after π−ε is a small turn.
        let mut v = Validator::new(l);
        let mut a = good(0);
        a.psi = std::f64::consts::PI - 0.01;
        let mut b = good(1);
        b.psi = -std::f64::consts::PI + 0.01;
        assert_eq!((v.check(&a), v.check(&b)), (Ok(()), Ok(())));
        assert_eq!(v.counts().implausible_jump, 0);
    }

    /// Catches a jump rule that never gives up (a re-datumed position reference would
    /// hold the ship forever) or gives up at once.
    #[test]
    fn a_persistent_jump_is_accepted_as_real_after_the_set_run() {
        let l = Limits {
            jump_accept_after: 4,
            ..Limits::default()
        };
        let mut v = Validator::new(l);
        assert_eq!(v.check(&good(0)), Ok(()));
        let moved = |k| {
            let mut s = good(k);
            s.x += 5_000.0;
            s
        };
        for k in 1..4 {
            assert_eq!(v.check(&moved(k)), Err(rejection::IMPLAUSIBLE_JUMP), "{k}");
        }
        assert_eq!(v.check(&moved(4)), Ok(()));
        assert_eq!(
            v.check(&moved(5)),
            Ok(()),
            "the new position is the reference"
        );
        assert_eq!(
            (v.counts().implausible_jump, v.counts().jumps_accepted),
            (3, 1)
        );
    }

    /// Catches repeated or older `seq`s getting through (`OUT_OF_SEQUENCE` never
    /// produced), and a rejected sample advancing the sequence.
    #[test]
    fn repeated_and_older_seqs_are_out_of_sequence() {
        let mut v = fed(10);
        assert_eq!(v.check(&good(9)), Err(rejection::OUT_OF_SEQUENCE), "repeat");
        assert_eq!(v.check(&good(3)), Err(rejection::OUT_OF_SEQUENCE), "older");
        assert_eq!(v.check(&good(10)), Ok(()));
        assert_eq!(v.check(&good(10)), Err(rejection::OUT_OF_SEQUENCE));
        assert_eq!(v.check(&good(12)), Ok(()), "a gap forward is in order");
        assert_eq!(v.counts().out_of_sequence, 3);
    }

    /// Catches a validator that refuses a restarted source forever (a new plant starts
    /// again at seq 0), or accepts a restart on the first older sample.
    #[test]
    fn a_persistent_increasing_older_sequence_is_a_restart() {
        let mut v = fed(100);
        for k in 0..3 {
            assert_eq!(v.check(&good(k)), Err(rejection::OUT_OF_SEQUENCE), "{k}");
        }
        let mut far = good(3);
        far.x = 900.0; // a new source, somewhere else: no jump against the old one.
        assert_eq!(v.check(&far), Ok(()));
        assert_eq!(v.counts().seq_restarts, 1);
        assert_eq!(v.check(&good(4)).err(), Some(rejection::IMPLAUSIBLE_JUMP));
    }

    /// Catches the source's flags being ignored: a state not flagged VALID, or flagged
    /// DEGRADED or STALE, must never reach the station keeper.
    #[test]
    fn states_not_valid_degraded_or_stale_are_rejected_by_cause() {
        let mut v = fed(1);
        let mut s = good(1);
        s.flags = state_flags::SOURCE_BRIDGE;
        assert_eq!(v.check(&s), Err(rejection::NOT_VALID));
        let mut s = good(2);
        s.flags |= state_flags::DEGRADED;
        assert_eq!(v.check(&s), Err(rejection::DEGRADED));
        let mut s = good(3);
        s.flags |= state_flags::STALE;
        assert_eq!(v.check(&s), Err(rejection::STALE));
        let mut s = good(4);
        s.flags |= state_flags::SAFE_MODE | state_flags::LAST_COMMAND_IN_TIME;
        assert_eq!(v.check(&s), Ok(()), "the plant's own flags are not faults");
        let c = v.counts();
        assert_eq!((c.not_valid, c.degraded, c.stale, c.accepted), (1, 1, 1, 2));
    }

    /// Catches the per-quantity contract ignored: a state without position or heading
    /// never reaches the keeper (`degraded`), one that only lacks the rate of turn and
    /// the log does (the observer estimates them), and a STALE state is accepted when
    /// its masks say which reading is old and rejected when they do not.
    #[test]
    fn the_masks_decide_what_the_observer_can_use() {
        let mut v = fed(1);
        for (k, missing) in [quantity::POSITION, quantity::HEADING]
            .into_iter()
            .enumerate()
        {
            let mut s = good(2 + k as u64);
            s.missing = missing;
            assert_eq!(v.check(&s), Err(rejection::DEGRADED), "missing {missing}");
        }
        let mut s = good(4);
        s.missing = quantity::YAW_RATE | quantity::SURGE | quantity::SWAY;
        (s.r, s.u, s.v) = (0.0, 0.0, 0.0);
        assert_eq!(v.check(&s), Ok(()));
        let mut s = good(5);
        s.flags |= state_flags::STALE;
        s.held = quantity::POSITION;
        s.age_position_s = 20.0;
        assert_eq!(v.check(&s), Ok(()), "stale, and the masks say what");
        let mut s = good(6);
        s.flags |= state_flags::STALE;
        assert_eq!(
            v.check(&s),
            Err(rejection::STALE),
            "stale, and no mask says what"
        );
    }

    /// Catches a limits file that replaces the vessel's defaults wholesale instead of
    /// overriding the keys it names, or that accepts an unknown key or a bad value.
    #[test]
    fn a_limits_file_overrides_only_its_keys_and_names_bad_fields() {
        let base = Limits::for_vessel(Units::new(100.0, 5.0), 0.04);
        let l = Limits::parse("max_jump_m = 3.5\n", "t.toml", base).unwrap();
        assert_eq!(l.max_jump_m, 3.5);
        assert_eq!(l.max_speed_mps, base.max_speed_mps);
        let e = Limits::parse("max_jump = 3.5\n", "t.toml", base).unwrap_err();
        assert!(e.to_string().contains("max_jump"), "{e}");
        let e = Limits::parse("max_speed_mps = -1.0\n", "t.toml", base).unwrap_err();
        assert!(e.to_string().contains("max_speed_mps"), "{e}");
        let e = Limits::parse("max_speed_mps = \"fast\"\n", "t.toml", base).unwrap_err();
        assert!(e.to_string().contains("max_speed_mps"), "{e}");
    }

    /// Catches default limits that reject the vessel's own normal states, and a
    /// validate() that accepts nonsense limits.
    #[test]
    fn default_limits_are_valid_and_bad_limits_are_named() {
        Limits::default().validate().unwrap();
        let bad = Limits {
            max_jump_m: f64::NAN,
            ..Limits::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("max_jump_m"), "{e}");
        let l = Limits::default();
        // Mariner at the default step: a tick is 0.83 s, 2·U0 = 15.4 m/s.
        assert!(l.max_jump_m > 20.0 && l.max_jump_m < 30.0, "{l:?}");
    }
}
