//! The simulated NMEA vessel's true state (`truth.csv` in a run directory), for the
//! station-keeping figures of a bridge run: the controller saw the bridge's states
//! (noisy, late, at the sensors' rates); whether the ship was held is a question about
//! where the ship really was.
//!
//! The file is the vessel's (`plant run --nmea-out … --truth-out FILE`):
//! `seq,t_sim,x,y,psi,u,v,r,rudder,thrust`, SI, one row per vessel tick.

use shared::VesselConfig;

use crate::metrics::Step;

/// The truth file's name in a run directory.
pub const TRUTH_FILE: &str = "truth.csv";

/// Non-dimensional steps of a truth file's text; a bad row is an error naming its line.
pub fn steps_of_truth(text: &str, vessel: &VesselConfig) -> Result<Vec<Step>, String> {
    let u = vessel.units();
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if i == 0 || line.trim().is_empty() {
            continue;
        }
        let mut v = [0.0f64; 10];
        let mut n = 0;
        for f in line.split(',') {
            if n == v.len() {
                n += 1;
                break;
            }
            v[n] = match f.trim().parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                _ => return Err(format!("truth line {}: bad value {f:?}", i + 1)),
            };
            n += 1;
        }
        if n != v.len() {
            return Err(format!("truth line {}: {n} fields, expected 10", i + 1));
        }
        out.push(Step {
            t: u.time_to_nd(v[1]),
            x: u.length_to_nd(v[2]),
            y: u.length_to_nd(v[3]),
            psi: v[4],
            u: u.speed_to_nd(v[5]),
            v: u.speed_to_nd(v[6]),
            r: u.yaw_rate_to_nd(v[7]),
            rudder: v[8],
            thrust: v[9],
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches columns read in the wrong order or units, and bad rows accepted silently.
    #[test]
    fn truth_rows_become_steps_and_bad_rows_are_errors() {
        let v = VesselConfig::mariner();
        let text = "seq,t_sim,x,y,psi,u,v,r,rudder,thrust\n\
                    0,0,0,160.93,0.1,7.7175,0,0,0,0\n\
                    1,20.85,804.65,0,-0.1,7.7175,0.5,0.001,0.02,0.01\n";
        let s = steps_of_truth(text, &v).unwrap();
        assert_eq!(s.len(), 2);
        assert!((s[0].y - 1.0).abs() < 1e-9 && (s[1].x - 5.0).abs() < 1e-9);
        assert!((s[0].u - 1.0).abs() < 1e-9);
        assert_eq!((s[1].psi, s[1].rudder, s[1].thrust), (-0.1, 0.02, 0.01));
        assert!(steps_of_truth("h\n1,2,3\n", &v)
            .unwrap_err()
            .contains("line 2"));
        assert!(steps_of_truth("h\n0,0,0,0,0,NaN,0,0,0,0\n", &v).is_err());
    }
}
