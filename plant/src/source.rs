//! Where the plant's states come from and where its commands go: the [`StateSource`]
//! trait the tick loop ([`crate::tick`]) is generic over, and [`SimSource`], the
//! Mariner simulator as a source.
//!
//! A source is one side of the loop's exchange: each tick the loop asks it for the state
//! to publish, and after the command wait it hands it the command for the coming period
//! (the controller's, the held one after a deadline miss, or the safe one). The tick
//! loop owns the clock, the deadline, hold/safe and every timing field; a source owns
//! only the physics (or the sensors and actuators).
//!
//! Two sources are planned: the simulated vessel here and the NMEA 0183 sensor bridge
//! (sensors in, rudder and thrust orders out), which lives in another crate. The trait is
//! therefore object-safe (`&mut dyn StateSource` works) and speaks only wire types
//! ([`StateSample`]) and plain arrays: no Mariner type appears in it.

use shared::sample::state_flags;
use shared::{StateSample, VesselConfig};

use crate::simulator::{clamp_to_vessel, Simulator};

/// A source failed; the tick loop stops the run with this error.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The source's model failed (e.g. the integration of a step diverged).
    #[error("model failed: {0}")]
    Model(String),
    /// The source lost its input or output (e.g. a sensor link closed).
    #[error("link failed: {0}")]
    Link(String),
}

/// A producer of vessel states and consumer of commands, driven by the tick loop.
///
/// Per tick the loop calls [`state`](Self::state) once (right after waking), publishes
/// the result, waits for the command, then calls [`apply`](Self::apply) once. Both are
/// on the hot path: they must not allocate, log or block beyond their own I/O.
pub trait StateSource {
    /// The state to publish for tick `seq`, read at `now_ns` (CLOCK_MONOTONIC, the wake
    /// time of the tick).
    ///
    /// The source fills the physical fields (`t_sim`, position, heading, speeds, yaw
    /// rate, the `rudder` and `thrust` actually in force) and its own flag bits
    /// (`SOURCE_SIM` or `SOURCE_BRIDGE`, `VALID`, `DEGRADED`, `STALE`). The loop then
    /// overwrites the fields it owns: `seq`, `t_pub_ns`, `wake_late_ns`,
    /// `consecutive_misses` and the flags `LAST_COMMAND_IN_TIME`, `SAFE_MODE`, `FINAL`.
    fn state(&mut self, seq: u64, now_ns: u64) -> Result<StateSample, SourceError>;

    /// Applies `command` (rudder rad, thrust X°) for the coming period and returns the
    /// command actually applied after the source's own limits (e.g. clamped to the
    /// vessel's rudder and thrust range). The simulator integrates one step `dt` with
    /// the inputs ramping from the previous command to this one; a bridge sends the
    /// orders to the actuators.
    fn apply(&mut self, command: [f64; 2]) -> Result<[f64; 2], SourceError>;
}

/// The Mariner simulator as a state source: states are the exact simulated states
/// (`SOURCE_SIM | VALID`) or, built with [`SimSource::measured_for_scenario`], as the
/// scenario's instruments report them (`[sensors]`, see
/// [`crate::sensors::Instruments`]), and each applied
/// command integrates one step `dt`. With [`SimSource::record_truth`] the true states
/// are kept, for the truth file the report judges the station keeping on.
#[derive(Debug, Clone)]
pub struct SimSource {
    /// The simulator (state, simulated time, inputs in force).
    pub sim: Simulator,
    vessel: VesselConfig,
    dt_s: f64,
    instruments: Option<crate::sensors::Instruments>,
    truth: Option<Vec<crate::nmea_vessel::TruthRow>>,
}

impl SimSource {
    /// The closed-loop simulator of `sc` on `vessel`, stepping the scenario's `dt`.
    pub fn for_scenario(
        sc: &shared::Scenario,
        vessel: &VesselConfig,
    ) -> Result<Self, shared::ConfigError> {
        Ok(Self {
            sim: Simulator::for_scenario(sc, vessel)?,
            vessel: vessel.clone(),
            dt_s: vessel.units().time_to_si(sc.scenario.dt),
            instruments: None,
            truth: None,
        })
    }

    /// [`Self::for_scenario`], its states reported through the scenario's instruments
    /// (`[sensors]`; the exact state without it): what the simulated plant process
    /// publishes. (The NMEA vessel, which encodes its own readings, uses the exact one.)
    pub fn measured_for_scenario(
        sc: &shared::Scenario,
        vessel: &VesselConfig,
    ) -> Result<Self, shared::ConfigError> {
        let mut s = Self::for_scenario(sc, vessel)?;
        s.instruments = sc.sensors.as_ref().map(crate::sensors::Instruments::new);
        Ok(s)
    }

    /// Keeps the true state of each of the first `ticks` ticks (reserved now: recording
    /// allocates nothing per tick; ticks beyond it are not kept).
    pub fn record_truth(mut self, ticks: usize) -> Self {
        self.truth = Some(Vec::with_capacity(ticks));
        self
    }

    /// The true states kept ([`Self::record_truth`]), in tick order.
    pub fn truth(&self) -> &[crate::nmea_vessel::TruthRow] {
        self.truth.as_deref().unwrap_or(&[])
    }

    /// Takes the true states kept (leaving none), without copying them.
    pub fn take_truth(&mut self) -> Vec<crate::nmea_vessel::TruthRow> {
        self.truth.take().unwrap_or_default()
    }

    /// Whether the states are the instruments' (the scenario has `[sensors]`).
    pub fn measured(&self) -> bool {
        self.instruments.is_some()
    }
}

impl StateSource for SimSource {
    fn state(&mut self, seq: u64, _now_ns: u64) -> Result<StateSample, SourceError> {
        let st = self.sim.state;
        let truth = StateSample {
            seq,
            t_sim: self.sim.t_s,
            x: st.x,
            y: st.y,
            psi: st.psi,
            u: self.vessel.units().speed_mps + st.du,
            v: st.v,
            r: st.r,
            rudder: self.sim.inputs.rudder,
            thrust: self.sim.inputs.thrust,
            flags: state_flags::SOURCE_SIM | state_flags::VALID,
            ..StateSample::default()
        };
        if let Some(rows) = self.truth.as_mut() {
            if rows.len() < rows.capacity() {
                rows.push(crate::nmea_vessel::TruthRow { seq, state: truth });
            }
        }
        Ok(match self.instruments.as_mut() {
            Some(ins) => ins.observe(&truth),
            None => truth,
        })
    }

    fn apply(&mut self, command: [f64; 2]) -> Result<[f64; 2], SourceError> {
        let next = clamp_to_vessel(&self.vessel, command);
        self.sim
            .step(next, self.dt_s)
            .map_err(|e| SourceError::Model(e.to_string()))?;
        Ok([next.rudder, next.thrust])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a simulator source that publishes something other than the simulator's
    /// own state, or that applies an unclamped order.
    #[test]
    fn the_sim_source_publishes_the_simulated_state_and_clamps_orders() {
        let sc = shared::Scenario::builtin("dp-calm").unwrap();
        let vessel = VesselConfig::mariner();
        let mut src = SimSource::for_scenario(&sc, &vessel).unwrap();
        let s0 = src.state(0, 123).unwrap();
        assert_eq!(s0.x, src.sim.state.x);
        assert_eq!(s0.flags, state_flags::SOURCE_SIM | state_flags::VALID);
        let applied = src.apply([10.0, 0.0]).unwrap();
        let max = vessel.limits.max_rudder_deg.to_radians();
        assert_eq!(applied[0], max);
        let s1 = src.state(1, 456).unwrap();
        assert_eq!(s1.rudder, max);
        assert!(s1.t_sim > s0.t_sim);
        // Object-safe: the loop can take any source behind a reference.
        let _dyn: &mut dyn StateSource = &mut src;
    }
}
