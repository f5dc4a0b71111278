//! The bounded consequence of silent or invalid input: after the hold limit without a
//! usable state the bridge sends the safe orders instead of the controller's, and says
//! so (episodes, ticks and tick ranges of `reference_lost`).
//!
//! A state is usable when it is `VALID` (a fresh position and heading). While it is
//! not, the controller holds its last orders; the bridge lets that go on for at most
//! [`crate::BridgeConfig::hold_limit_s`] of its clock (`t_sim`: the instruments' time,
//! a silence counted at the receive clock's rate), then sends rudder 0 and thrust 0
//! until a usable state comes back. The guard is armed by the first usable state: before
//! it the controller has never acted on anything, and its orders are the initial ones.
//!
//! No allocation per tick: the list of episodes has a fixed capacity
//! ([`MAX_LISTED`]); later episodes are counted, not listed.

use serde::Serialize;

/// Episodes listed in full; more are only counted.
pub const MAX_LISTED: usize = 64;

/// The safe orders (rudder rad, thrust X°).
pub const SAFE_ORDERS: [f64; 2] = [0.0, 0.0];

/// One episode of the safe orders: from its first tick to its last.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LostEpisode {
    /// First tick with the safe orders.
    pub first_tick: u64,
    /// Last tick with the safe orders so far.
    pub last_tick: u64,
    /// The bridge's `t_sim` of the last usable state before it (s).
    pub last_usable_t_s: f64,
    /// The bridge's `t_sim` at the first tick of the safe orders (s).
    pub t_s: f64,
}

/// The reference-lost record of a run, for the summary and the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceLost {
    /// The hold limit (s of the bridge's clock).
    pub hold_limit_s: f64,
    /// Episodes of the safe orders.
    pub episodes: u64,
    /// Ticks with the safe orders.
    pub ticks: u64,
    /// The first [`MAX_LISTED`] episodes.
    pub ranges: Vec<LostEpisode>,
    /// Episodes beyond those listed.
    pub not_listed: u64,
}

/// The guard: decides per tick whether the safe orders replace the controller's.
#[derive(Debug, Clone)]
pub struct HoldGuard {
    limit_s: f64,
    last_usable_t: Option<f64>,
    lost: bool,
    /// The episode in force is in `record.ranges`.
    listed: bool,
    record: ReferenceLost,
}

impl HoldGuard {
    /// A guard with the hold limit `limit_s` (validated by the caller).
    pub fn new(limit_s: f64) -> Self {
        Self {
            limit_s,
            last_usable_t: None,
            lost: false,
            listed: false,
            record: ReferenceLost {
                hold_limit_s: limit_s,
                episodes: 0,
                ticks: 0,
                ranges: Vec::with_capacity(MAX_LISTED),
                not_listed: 0,
            },
        }
    }

    /// Takes tick `seq`'s state (its `t_sim`, whether it is usable); returns whether
    /// the safe orders are due for this tick.
    pub fn observe(&mut self, seq: u64, t_s: f64, usable: bool) -> bool {
        if usable {
            self.last_usable_t = Some(t_s);
            self.lost = false;
            return false;
        }
        let Some(last) = self.last_usable_t else {
            return false;
        };
        if t_s - last > self.limit_s {
            let r = &mut self.record;
            if !self.lost {
                r.episodes += 1;
                self.listed = r.ranges.len() < MAX_LISTED;
                if self.listed {
                    r.ranges.push(LostEpisode {
                        first_tick: seq,
                        last_tick: seq,
                        last_usable_t_s: last,
                        t_s,
                    });
                } else {
                    r.not_listed += 1;
                }
            } else if self.listed {
                if let Some(e) = r.ranges.last_mut() {
                    e.last_tick = seq;
                }
            }
            r.ticks += 1;
            self.lost = true;
        }
        self.lost
    }

    /// Whether the safe orders are in force.
    pub fn lost(&self) -> bool {
        self.lost
    }

    /// The record so far.
    pub fn record(&self) -> &ReferenceLost {
        &self.record
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches orders held without bound (no safe orders after the limit), safe orders
    /// before the limit or before any usable state, an episode that does not end when
    /// usable states return, and a record that miscounts.
    #[test]
    fn safe_orders_after_the_hold_limit_until_usable_again() {
        let mut g = HoldGuard::new(2.0);
        assert!(!g.observe(0, 0.0, false), "not armed before a usable state");
        assert!(!g.observe(1, 1.0, true));
        let due: Vec<bool> = (2..=8)
            .map(|k| g.observe(k, k as f64 * 0.5, false))
            .collect();
        // t = 1.0 last usable; 3.0 is at the limit, 3.5 past it.
        assert_eq!(due, [false, false, false, false, false, true, true]);
        assert!(!g.observe(9, 4.5, true));
        assert!(!g.observe(10, 5.0, false));
        let r = g.record();
        assert_eq!((r.episodes, r.ticks), (1, 2));
        assert_eq!((r.ranges[0].first_tick, r.ranges[0].last_tick), (7, 8));
        assert_eq!(r.ranges[0].last_usable_t_s, 1.0);
    }
}
