//! Latitude/longitude ↔ local flat-earth metres about a datum (WGS-84).
//!
//! x points north, y east: with heading ψ measured clockwise from north this is the
//! project's frame (y to starboard of x when ψ = 0). Distances use the WGS-84 radii of
//! curvature at the datum: meridional M for north, prime vertical N·cos φ₀ for east.
//! The approximation is good to a few centimetres within a few kilometres; farther away
//! the east scale drifts (≈ 1 % at 100 km north or south of the datum), so positions
//! beyond [`crate::config::BridgeConfig::datum_far_m`] are flagged by the state
//! assembly (see `docs/nmea.md`).

use std::f64::consts::PI;

/// WGS-84 semi-major axis (m).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A geodetic point (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    /// Latitude (deg, north positive), in [-90, 90].
    pub lat_deg: f64,
    /// Longitude (deg, east positive), in [-180, 180].
    pub lon_deg: f64,
}

/// A bad datum.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatumError {
    /// Not two comma-separated numbers.
    #[error("--datum: expected LAT,LON in decimal degrees (e.g. 59.91,10.75), got {0:?}")]
    Format(String),
    /// A coordinate out of range.
    #[error("--datum {field}: {value} is outside [{min}, {max}] degrees")]
    OutOfRange {
        /// `latitude` or `longitude`.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
}

impl LatLon {
    /// A checked point. Latitudes beyond ±89° are refused: the flat-earth frame
    /// degenerates near the poles.
    pub fn new(lat_deg: f64, lon_deg: f64) -> Result<Self, DatumError> {
        let check = |field, value: f64, lim: f64| {
            if value.is_finite() && value.abs() <= lim {
                Ok(value)
            } else {
                Err(DatumError::OutOfRange {
                    field,
                    value,
                    min: -lim,
                    max: lim,
                })
            }
        };
        Ok(Self {
            lat_deg: check("latitude", lat_deg, 89.0)?,
            lon_deg: check("longitude", lon_deg, 180.0)?,
        })
    }

    /// Parses `LAT,LON` (decimal degrees).
    pub fn parse(s: &str) -> Result<Self, DatumError> {
        let (lat, lon) = s
            .split_once(',')
            .ok_or_else(|| DatumError::Format(s.to_string()))?;
        let num = |t: &str| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| DatumError::Format(s.to_string()))
        };
        Self::new(num(lat)?, num(lon)?)
    }
}

/// The local frame about a datum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    datum: LatLon,
    lat0: f64,
    lon0: f64,
    /// Metres per radian of latitude at the datum (M).
    m_per_rad_lat: f64,
    /// Metres per radian of longitude at the datum (N·cos φ₀).
    m_per_rad_lon: f64,
}

/// Wraps an angle (rad) into (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

impl LocalFrame {
    /// The frame about `datum`.
    pub fn new(datum: LatLon) -> Self {
        let e2 = WGS84_F * (2.0 - WGS84_F);
        let lat0 = datum.lat_deg.to_radians();
        let s2 = lat0.sin().powi(2);
        let w = (1.0 - e2 * s2).sqrt();
        let n = WGS84_A / w;
        let m = WGS84_A * (1.0 - e2) / (w * w * w);
        Self {
            datum,
            lat0,
            lon0: datum.lon_deg.to_radians(),
            m_per_rad_lat: m,
            m_per_rad_lon: n * lat0.cos(),
        }
    }

    /// The datum.
    pub fn datum(&self) -> LatLon {
        self.datum
    }

    /// (x north, y east) in metres. Longitude differences wrap across ±180°.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let dlat = lat_deg.to_radians() - self.lat0;
        let dlon = wrap_pi(lon_deg.to_radians() - self.lon0);
        (dlat * self.m_per_rad_lat, dlon * self.m_per_rad_lon)
    }

    /// The inverse of [`LocalFrame::to_local`] (degrees).
    pub fn to_geodetic(&self, x: f64, y: f64) -> (f64, f64) {
        let lat = self.lat0 + x / self.m_per_rad_lat;
        let lon = wrap_pi(self.lon0 + y / self.m_per_rad_lon);
        (lat.to_degrees(), lon.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches wrong radii of curvature: one arc-minute of latitude at 45° is 1852.2 m
    /// on WGS-84 (M = 6 367 382 m), and one of longitude 1314.2 m (N·cos φ).
    #[test]
    fn arc_minute_lengths_at_45_degrees() {
        let f = LocalFrame::new(LatLon::new(45.0, 0.0).unwrap());
        let (x, _) = f.to_local(45.0 + 1.0 / 60.0, 0.0);
        let (_, y) = f.to_local(45.0, 1.0 / 60.0);
        assert!((x - 1852.2).abs() < 0.5, "{x}");
        assert!((y - 1314.2).abs() < 0.5, "{y}");
    }

    /// Catches a lost sign or axis swap, and a broken wrap at the antimeridian.
    #[test]
    fn axes_signs_inverse_and_antimeridian() {
        let f = LocalFrame::new(LatLon::new(-33.9, 179.999).unwrap());
        let (x, y) = f.to_local(-33.8, -179.999);
        assert!(x > 11_000.0 && y > 150.0 && y < 200.0, "{x} {y}");
        let (lat, lon) = f.to_geodetic(x, y);
        assert!((lat + 33.8).abs() < 1e-9 && (lon + 179.999).abs() < 1e-9);
    }

    /// Catches a datum parser that accepts nonsense or names the wrong field.
    #[test]
    fn datum_parse_errors_name_the_field_and_range() {
        assert_eq!(LatLon::parse("59.9, 10.7").unwrap().lon_deg, 10.7);
        let e = LatLon::parse("95,10").unwrap_err().to_string();
        assert_eq!(e, "--datum latitude: 95 is outside [-89, 89] degrees");
        let e = LatLon::parse("10,181").unwrap_err().to_string();
        assert!(e.contains("longitude") && e.contains("[-180, 180]"), "{e}");
        assert!(matches!(LatLon::parse("10"), Err(DatumError::Format(_))));
        assert!(matches!(LatLon::parse("a,b"), Err(DatumError::Format(_))));
    }
}
