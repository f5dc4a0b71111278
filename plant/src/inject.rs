//! Bad-sample injection, for tests only: `plant run --inject-bad KIND@TICK[,KIND@TICK…]`
//! corrupts the state published at each listed tick, so that a test can check that the
//! controller rejects it, holds, counts the cause and recovers.
//!
//! Kinds (what the state of that tick carries instead of the truth):
//!
//! | kind         | corruption                                   | controller's cause  |
//! |--------------|----------------------------------------------|---------------------|
//! | `nan`        | `x` = NaN                                    | `non_finite`        |
//! | `inf`        | `r` = +inf                                   | `non_finite`        |
//! | `range`      | `u` = 60 m/s (beyond any ship's speed)       | `out_of_range`      |
//! | `heading`    | `ψ` + 10⁴ rad (beyond the ±100-turn range)   | `out_of_range`      |
//! | `jump`       | `x` + 1000 m (one tick)                      | `implausible_jump`  |
//! | `repeat-seq` | `seq` = the previous tick's                  | `out_of_sequence`   |
//! | `old-seq`    | `seq` = 10 ticks back                        | `out_of_sequence`   |
//!
//! Only the published copy is corrupted: the simulation goes on with the true state.
//! A state with a repeated or old `seq` is answered (if at all) with a command for that
//! `seq`, so the plant misses the tick's deadline and holds: that miss is part of the
//! fault. The injection sits in the port ([`InjectingPort`]), after the tick loop has
//! filled `seq`; its per-tick cost is one comparison, with no allocation.

use shared::ipc::IpcError;
use shared::{CommandSample, StateSample, TickSample};

use crate::tick::CommandPort;

/// One kind of corruption.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadKind {
    /// `x` = NaN.
    Nan,
    /// `r` = +inf.
    Inf,
    /// `u` beyond physical.
    Range,
    /// `ψ` outside ±2π.
    Heading,
    /// `x` jumps 1000 m.
    Jump,
    /// `seq` repeats the previous tick's.
    RepeatSeq,
    /// `seq` of 10 ticks back.
    OldSeq,
}

impl BadKind {
    /// Every kind with its name on the command line.
    pub const ALL: [(BadKind, &'static str); 7] = [
        (BadKind::Nan, "nan"),
        (BadKind::Inf, "inf"),
        (BadKind::Range, "range"),
        (BadKind::Heading, "heading"),
        (BadKind::Jump, "jump"),
        (BadKind::RepeatSeq, "repeat-seq"),
        (BadKind::OldSeq, "old-seq"),
    ];

    /// The kind's name on the command line.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .map_or("?", |(_, n)| n)
    }

    /// Corrupts `s` (whose `seq` is its tick) in place.
    pub fn apply(self, s: &mut StateSample) {
        match self {
            BadKind::Nan => s.x = f64::NAN,
            BadKind::Inf => s.r = f64::INFINITY,
            BadKind::Range => s.u = 60.0,
            BadKind::Heading => s.psi += 1.0e4,
            BadKind::Jump => s.x += 1000.0,
            BadKind::RepeatSeq => s.seq = s.seq.saturating_sub(1),
            BadKind::OldSeq => s.seq = s.seq.saturating_sub(10),
        }
    }
}

/// A bad `--inject-bad` argument.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InjectError {
    /// An item is not `KIND@TICK`.
    #[error("--inject-bad: {item:?} is not KIND@TICK (kinds: {kinds})")]
    Syntax {
        /// The item.
        item: String,
        /// The accepted kinds.
        kinds: String,
    },
    /// Unknown kind.
    #[error("--inject-bad: unknown kind {kind:?} (allowed: {kinds})")]
    Kind {
        /// The kind given.
        kind: String,
        /// The accepted kinds.
        kinds: String,
    },
    /// The tick is not a whole number in range.
    #[error("--inject-bad: tick {tick:?} of {item:?} must be a whole number in [1, {max}]")]
    Tick {
        /// The tick given.
        tick: String,
        /// The item.
        item: String,
        /// The largest tick allowed (the last tick of the run).
        max: u64,
    },
    /// Two injections on one tick.
    #[error("--inject-bad: two injections at tick {0} (one per tick)")]
    Duplicate(u64),
}

/// The injections of a run, in tick order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Plan {
    items: Vec<(u64, BadKind)>,
}

impl Plan {
    /// Parses `KIND@TICK[,KIND@TICK…]` for a run of `steps` ticks: ticks must lie in
    /// `[1, steps − 1]` (tick 0 is the handshake), one injection per tick.
    pub fn parse(spec: &str, steps: u64) -> Result<Self, InjectError> {
        let kinds = || {
            BadKind::ALL
                .iter()
                .map(|(_, n)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let max = steps.saturating_sub(1);
        let mut items = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (kind, tick) = item.split_once('@').ok_or_else(|| InjectError::Syntax {
                item: item.to_string(),
                kinds: kinds(),
            })?;
            let k = BadKind::ALL
                .iter()
                .find(|(_, n)| *n == kind.trim())
                .map(|(k, _)| *k)
                .ok_or_else(|| InjectError::Kind {
                    kind: kind.to_string(),
                    kinds: kinds(),
                })?;
            let t = tick
                .trim()
                .parse::<u64>()
                .ok()
                .filter(|t| (1..=max).contains(t))
                .ok_or_else(|| InjectError::Tick {
                    tick: tick.to_string(),
                    item: item.to_string(),
                    max,
                })?;
            items.push((t, k));
        }
        if items.is_empty() {
            return Err(InjectError::Syntax {
                item: spec.to_string(),
                kinds: kinds(),
            });
        }
        items.sort_by_key(|i| i.0);
        if let Some(w) = items.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(InjectError::Duplicate(w[0].0));
        }
        Ok(Self { items })
    }

    /// The injections as (tick, kind), in tick order.
    pub fn items(&self) -> &[(u64, BadKind)] {
        &self.items
    }
}

/// A [`CommandPort`] that corrupts the states of the planned ticks on their way out.
pub struct InjectingPort<'p, P: CommandPort + ?Sized> {
    inner: &'p mut P,
    plan: Plan,
    next: usize,
    injected: u64,
}

impl<'p, P: CommandPort + ?Sized> InjectingPort<'p, P> {
    /// Wraps `inner` with `plan`.
    pub fn new(inner: &'p mut P, plan: Plan) -> Self {
        Self {
            inner,
            plan,
            next: 0,
            injected: 0,
        }
    }

    /// States corrupted so far.
    pub fn injected(&self) -> u64 {
        self.injected
    }
}

impl<P: CommandPort + ?Sized> CommandPort for InjectingPort<'_, P> {
    fn publish_state(&mut self, state: &StateSample) -> Result<(), IpcError> {
        while self
            .plan
            .items
            .get(self.next)
            .is_some_and(|(t, _)| *t < state.seq)
        {
            self.next += 1;
        }
        match self.plan.items.get(self.next) {
            Some(&(t, kind)) if t == state.seq => {
                self.next += 1;
                self.injected += 1;
                let mut bad = *state;
                kind.apply(&mut bad);
                self.inner.publish_state(&bad)
            }
            _ => self.inner.publish_state(state),
        }
    }

    fn publish_tick(&mut self, tick: &TickSample) {
        self.inner.publish_tick(tick);
    }

    fn try_recv(&mut self) -> Option<CommandSample> {
        self.inner.try_recv()
    }

    fn wait(&mut self, timeout_ns: u64) {
        self.inner.wait(timeout_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a parser that accepts tick 0 (the handshake), ticks past the run,
    /// unknown kinds or two injections on one tick, and one that loses the order.
    #[test]
    fn the_plan_parses_and_refuses_bad_items_by_name() {
        let p = Plan::parse("jump@30, nan@10,old-seq@20", 100).unwrap();
        assert_eq!(
            p.items(),
            &[
                (10, BadKind::Nan),
                (20, BadKind::OldSeq),
                (30, BadKind::Jump)
            ]
        );
        for kind in BadKind::ALL {
            let p = Plan::parse(&format!("{}@5", kind.1), 10).unwrap();
            assert_eq!(p.items(), &[(5, kind.0)]);
            assert_eq!(kind.0.name(), kind.1);
        }
        assert!(matches!(
            Plan::parse("nan@0", 10),
            Err(InjectError::Tick { .. })
        ));
        assert!(matches!(
            Plan::parse("nan@10", 10),
            Err(InjectError::Tick { .. })
        ));
        assert!(matches!(
            Plan::parse("nan@x", 10),
            Err(InjectError::Tick { .. })
        ));
        assert!(matches!(
            Plan::parse("nan", 10),
            Err(InjectError::Syntax { .. })
        ));
        assert!(matches!(
            Plan::parse("", 10),
            Err(InjectError::Syntax { .. })
        ));
        let e = Plan::parse("zero@3", 10).unwrap_err();
        assert!(e.to_string().contains("repeat-seq"), "{e}");
        assert_eq!(
            Plan::parse("nan@3,inf@3", 10),
            Err(InjectError::Duplicate(3))
        );
    }

    #[derive(Default)]
    struct Rec(Vec<StateSample>);
    impl CommandPort for Rec {
        fn publish_state(&mut self, s: &StateSample) -> Result<(), IpcError> {
            self.0.push(*s);
            Ok(())
        }
        fn publish_tick(&mut self, _: &TickSample) {}
        fn try_recv(&mut self) -> Option<CommandSample> {
            None
        }
        fn wait(&mut self, _: u64) {}
    }

    /// Catches an injector that corrupts the wrong tick, corrupts the same tick twice
    /// (the handshake republishes tick 0; a republished state must not shift the plan),
    /// or applies the wrong corruption.
    #[test]
    fn the_port_corrupts_exactly_the_planned_ticks() {
        let plan = Plan::parse("nan@2,repeat-seq@3,old-seq@15,heading@16", 20).unwrap();
        let mut rec = Rec::default();
        let mut port = InjectingPort::new(&mut rec, plan);
        for k in 0..20 {
            let s = StateSample {
                seq: k,
                x: 5.0,
                psi: 0.1,
                ..StateSample::default()
            };
            port.publish_state(&s).unwrap();
            if k == 0 {
                port.publish_state(&s).unwrap(); // a handshake republication
            }
        }
        assert_eq!(port.injected(), 4);
        let seqs: Vec<u64> = rec.0.iter().map(|s| s.seq).collect();
        assert_eq!(&seqs[..5], &[0, 0, 1, 2, 2], "tick 3 carries seq 2");
        assert_eq!(seqs[16], 5, "tick 15 carries seq 5");
        assert!(rec.0[3].x.is_nan() && rec.0[2].x == 5.0 && rec.0[4].x == 5.0);
        assert!(rec.0[17].psi > 1.0e4);
        let clean = rec.0.iter().filter(|s| s.x == 5.0 && s.psi == 0.1).count();
        assert_eq!(clean, 21 - 2);
    }
}
