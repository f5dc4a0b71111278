//! The sliding training window: the latest `K + max(m_u, m_y)` accepted samples, oldest
//! dropped when a new one arrives, with the heading unwrapped across the window.
//!
//! Storage is allocated once, at construction; pushing never allocates.

use super::config::{N_INPUTS, N_OUTPUTS};
use glam::DMat2;

/// Index of ψ in the output vector.
pub(crate) const PSI: usize = 2;

/// Wraps an angle difference into `(−π, π]`.
pub(crate) fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a - TAU * (a / TAU).round();
    if w <= -PI {
        w + TAU
    } else if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Ring buffer of samples `(U(k), Y(k))`, ψ stored unwrapped (continuous).
///
/// Mirrored: every sample is written twice, at its slot `s` and at `s + cap`, so the
/// window's samples are always one contiguous run starting at the oldest (`head`) and
/// a logical index is a plain offset — no `%` (an integer division, ~25 cycles) on the
/// training path's ~150 reads per step.
///
/// With `rotations`, each sample also keeps the ground-frame rotation of its (unwrapped)
/// heading, `DMat2::from_angle(ψ)`, made once as the sample enters: the decomposition's
/// linear terms need it for every row of every training, and a `sin_cos` is the dearest
/// scalar call of the step (the same value, so the same rotation, as one made per row).
#[derive(Debug, Clone)]
pub(crate) struct Window {
    u: Vec<[f64; N_INPUTS]>,
    y: Vec<[f64; N_OUTPUTS]>,
    /// Rotations by each sample's ψ (mirrored as `u` and `y`; empty without `rotations`).
    rot: Vec<DMat2>,
    cap: usize,
    /// Physical index of the oldest sample (`< cap`).
    head: usize,
    len: usize,
    /// ψ of the latest sample as the caller gave it.
    last_raw_psi: f64,
}

impl Window {
    /// An empty window holding at most `cap` samples (`cap ≥ 1`), keeping each sample's
    /// heading rotation when `rotations`.
    pub(crate) fn new(cap: usize, rotations: bool) -> Self {
        Self {
            u: vec![[0.0; N_INPUTS]; 2 * cap],
            y: vec![[0.0; N_OUTPUTS]; 2 * cap],
            rot: vec![DMat2::IDENTITY; if rotations { 2 * cap } else { 0 }],
            cap,
            head: 0,
            len: 0,
            last_raw_psi: 0.0,
        }
    }

    pub(crate) fn capacity(&self) -> usize {
        self.cap
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    pub(crate) fn is_full(&self) -> bool {
        self.len == self.capacity()
    }

    pub(crate) fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// Appends a sample (ψ as the caller gives it), dropping the oldest when full.
    pub(crate) fn push(&mut self, u: [f64; N_INPUTS], mut y: [f64; N_OUTPUTS]) {
        let raw = y[PSI];
        if let Some(prev) = self.latest_y() {
            y[PSI] = prev[PSI] + wrap_pi(raw - self.last_raw_psi);
        }
        self.last_raw_psi = raw;
        let cap = self.capacity();
        let slot = if self.len < cap {
            self.len += 1;
            (self.head + self.len - 1) % cap
        } else {
            let s = self.head;
            self.head = (self.head + 1) % cap;
            s
        };
        self.u[slot] = u;
        self.y[slot] = y;
        self.u[slot + cap] = u;
        self.y[slot + cap] = y;
        if !self.rot.is_empty() {
            let r = DMat2::from_angle(y[PSI]);
            self.rot[slot] = r;
            self.rot[slot + cap] = r;
        }
    }

    /// The rotation by the heading of logical sample `i` (`i < len`; a window made with
    /// `rotations`).
    #[inline]
    pub(crate) fn rot(&self, i: usize) -> &DMat2 {
        &self.rot[self.head + i]
    }

    /// Input of logical sample `i` (0 = oldest, `i < len`).
    #[inline]
    pub(crate) fn u(&self, i: usize) -> [f64; N_INPUTS] {
        self.u[self.head + i]
    }

    /// Output of logical sample `i` (0 = oldest, `i < len`), ψ unwrapped.
    #[inline]
    pub(crate) fn y(&self, i: usize) -> [f64; N_OUTPUTS] {
        self.y[self.head + i]
    }

    /// The inputs of the window's samples, oldest first (contiguous).
    #[inline]
    pub(crate) fn us(&self) -> &[[f64; N_INPUTS]] {
        &self.u[self.head..self.head + self.len]
    }

    /// The outputs of the window's samples, oldest first (contiguous, ψ unwrapped).
    #[inline]
    pub(crate) fn ys(&self) -> &[[f64; N_OUTPUTS]] {
        &self.y[self.head..self.head + self.len]
    }

    pub(crate) fn latest_y(&self) -> Option<[f64; N_OUTPUTS]> {
        (self.len > 0).then(|| self.y(self.len - 1))
    }

    pub(crate) fn latest_u(&self) -> Option<[f64; N_INPUTS]> {
        (self.len > 0).then(|| self.u(self.len - 1))
    }

    /// `raw ψ − unwrapped ψ` of the latest sample (a multiple of 2π).
    pub(crate) fn psi_offset(&self) -> f64 {
        self.latest_y().map_or(0.0, |y| self.last_raw_psi - y[PSI])
    }

    /// ψ of the latest sample as the caller gave it.
    pub(crate) fn last_raw_psi(&self) -> f64 {
        self.last_raw_psi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn drops_oldest_and_unwraps_heading() {
        let mut w = Window::new(3, false);
        let psis = [3.0, -3.0, -2.9, 3.1];
        for (i, p) in psis.iter().enumerate() {
            w.push([i as f64, 0.0], [0.0, 0.0, *p, 0.0, 0.0, 0.0]);
        }
        assert!(w.is_full());
        assert_eq!(w.u(0)[0], 1.0);
        assert_eq!(w.u(2)[0], 3.0);
        // -3.0 follows 3.0 across the ±π cut: unwrapped it is 2π − 3.
        assert!((w.y(0)[PSI] - (2.0 * PI - 3.0)).abs() < 1e-12);
        assert!((w.y(1)[PSI] - (2.0 * PI - 2.9)).abs() < 1e-12);
        // 3.1 after -2.9 goes back down across the cut.
        assert!((w.y(2)[PSI] - 3.1).abs() < 1e-12);
        assert!(w.psi_offset().abs() < 1e-12);
        // The contiguous views are the logical samples, oldest first, after wrapping.
        let us: Vec<f64> = w.us().iter().map(|u| u[0]).collect();
        assert_eq!(us, [1.0, 2.0, 3.0]);
        assert_eq!(w.ys().len(), 3);
        assert_eq!(w.ys()[2], w.y(2));
        for _ in 0..4 {
            let n = w.u(2)[0] + 1.0;
            w.push([n, 0.0], [0.0; 6]);
            let us: Vec<f64> = w.us().iter().map(|u| u[0]).collect();
            assert_eq!(us, [n - 2.0, n - 1.0, n], "after pushing {n}");
        }
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!(w.rot.is_empty(), "no rotations kept unless asked for");
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
    }

    /// Each sample's kept rotation is exactly the one its unwrapped heading gives, at
    /// every logical index, across the ±π cut, as the ring wraps and after a clear.
    /// Catches a rotation stored at the wrong slot (or only in one mirror half), made from
    /// the raw instead of the unwrapped ψ, or not refreshed as samples are dropped.
    #[test]
    fn kept_rotations_are_those_of_the_unwrapped_headings() {
        let mut w = Window::new(4, true);
        let check = |w: &Window, when: &str| {
            for i in 0..w.len() {
                let want = DMat2::from_angle(w.y(i)[PSI]);
                assert_eq!(*w.rot(i), want, "sample {i} {when}");
            }
        };
        for k in 0..11 {
            // Steps of 1.3 rad cross the cut every few samples.
            let raw = wrap_pi(1.3 * k as f64);
            w.push([k as f64, 0.0], [0.0, 0.0, raw, 0.0, 0.0, 0.0]);
            check(&w, &format!("after {} pushes", k + 1));
        }
        assert!(w.y(3)[PSI] > PI, "the headings were unwrapped past π");
        w.clear();
        w.push([0.0; 2], [0.0, 0.0, -2.0, 0.0, 0.0, 0.0]);
        check(&w, "after a clear");
    }
}
