//! Property tests: arbitrary bytes never panic the reader or any parser, every line is
//! counted exactly once, and a line with a bad checksum never yields data or a valid
//! state.

use bridge::config::BridgeConfig;
use bridge::nmea::line::{checksum, classify, ChecksumPolicy, LineClass};
use bridge::nmea::sentences::{parse, SentenceKind};
use bridge::nmea::Reader;
use bridge::state::StateAssembler;
use proptest::prelude::*;
use shared::sample::state_flags;

const KINDS: [&str; 14] = [
    "GGA", "RMC", "GNS", "GLL", "VTG", "VHW", "HDT", "THS", "HDG", "ROT", "VBW", "RSA", "ROR",
    "TRC",
];

/// Field text that looks almost like NMEA: digits, signs, dots, letters, empties.
fn fields() -> impl Strategy<Value = String> {
    proptest::collection::vec("[0-9.,+\\-NSEWAVTMKDnaif]{0,12}", 0..16).prop_map(|v| v.join(","))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]

    /// Catches panics (index, slicing on non-UTF-8, unwrap) in the splitter, framing and
    /// parsers on raw bytes, and lines counted twice or not at all.
    #[test]
    fn arbitrary_bytes_never_panic_and_every_line_is_counted(
        chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 0..8),
        policy in prop_oneof![Just(ChecksumPolicy::Require), Just(ChecksumPolicy::AcceptMissing)],
    ) {
        let mut r = Reader::new(policy);
        let mut n = 0u64;
        for c in &chunks {
            r.feed(c, &mut |_| n += 1);
        }
        r.finish(&mut |_| n += 1);
        let c = r.counters();
        prop_assert_eq!(c.outcomes(), c.lines);
        prop_assert_eq!(c.accepted, n);
    }

    /// Catches parser panics on well-framed sentences with hostile fields, for every type
    /// we read (these reach the parsers, unlike random bytes, which framing stops).
    #[test]
    fn every_parser_survives_hostile_fields(
        talker in "[A-Z]{2}",
        kind in proptest::sample::select(KINDS.to_vec()),
        f in fields(),
    ) {
        let body = format!("{talker}{kind},{f}");
        let line = format!("${body}*{:02X}", checksum(body.as_bytes()));
        if let LineClass::Sentence(frame) = classify(line.as_bytes(), ChecksumPolicy::Require) {
            if let Ok(d) = parse(&frame) {
                prop_assert!(SentenceKind::from_formatter(&frame.kind) == Some(d.kind));
            }
        }
    }

    /// Catches a corrupted line being trusted: any single-bit change of a good sentence
    /// must either fail its checksum or still be the same good sentence — and a state fed
    /// only corrupted position/heading lines is never VALID.
    #[test]
    fn bad_checksum_never_yields_a_valid_state(
        which in 0usize..4,
        byte in 1usize..40,
        bit in 0u8..8,
    ) {
        let good = [
            "$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F",
            "$GNRMC,201153.000,A,5543.5012,N,01221.2129,E,0.00,175.67,070326,,,A,V*05",
            "$HETHS,191.75,A*16",
            "$HEHDT,41.87,T*25",
        ][which];
        let mut bytes = good.as_bytes().to_vec();
        let i = byte.min(bytes.len() - 4); // flip inside the checksummed body
        bytes[i] ^= 1 << bit;
        let mut r = Reader::new(ChecksumPolicy::Require);
        let mut state = StateAssembler::new(BridgeConfig::default(), None, 0);
        r.feed(&bytes, &mut |d| state.apply(&d, 0));
        r.finish(&mut |d| state.apply(&d, 0));
        let c = r.counters();
        // A single-bit flip in the body always changes the XOR: never accepted.
        prop_assert_eq!(c.accepted, 0, "{:?}", c);
        let s = state.sample_at(0, 0);
        prop_assert_eq!(s.flags & state_flags::VALID, 0);
    }
}
