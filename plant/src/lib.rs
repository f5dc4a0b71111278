//! The plant: a Mariner-class ship simulation and the process that runs it.
//!
//! * [`model`]: the 3-DOF manoeuvring equations.
//! * [`integrator`]: Runge–Kutta–Fehlberg 4(5) with error control, and fixed-step paths.
//! * [`environment`]: uniform current and disturbance harmonics.
//! * [`process`]: the plant process: the simulator on the tick loop over iceoryx2.
//! * [`tick`]: the tick loop (schedule, deadline, command wait, hold/safe, skipped
//!   periods, tick records), generic over the state source, clock and ports.
//! * [`source`]: the state-source trait the tick loop drives, and the simulator as one.
//! * [`bridge_source`]: the NMEA sensor bridge as the tick loop's other source.
//! * [`nmea_vessel`]: the simulated vessel that speaks NMEA and obeys ROR/TRC.
//! * [`sensor_bridge`]: the `sensor-bridge` command line (`run`, `decode`, `monitor`).
//! * [`simulator`]: one step of simulated time with inputs ramping across it.
//! * [`inject`]: bad-sample injection for tests (`plant run --inject-bad`).
//! * [`identify`]: the step test that measures the one-step input sensitivities.
//! * [`manoeuvre`]: the turning circle and zigzag trials.
//! * [`cli`]: the `plant` command line.
//! * [`sensors`]: what the instruments report (noise, rates, dropouts; seeded).

pub mod bridge_source;
pub mod cli;
pub mod environment;
pub mod identify;
pub mod inject;
pub mod integrator;
pub mod manoeuvre;
pub mod model;
pub mod nmea_vessel;
pub mod process;
pub mod sensor_bridge;
pub mod sensors;
pub mod simulator;
pub mod source;
pub mod tick;

pub use model::{Inputs, Mariner, ShipState};
