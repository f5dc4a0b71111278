//! The per-tick path allocates nothing: reading bytes (TAG blocks and resynchronisation
//! included) into decoded sentences, applying them to the state (redundant receivers and
//! gyros on two inputs too), sampling it (the reference vote), and encoding a command.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use bridge::command::CommandEncoder;
use bridge::config::{BridgeConfig, ThrustMap};
use bridge::nmea::encode::{encode_gga, encode_ths, SentenceBuf};
use bridge::nmea::line::ChecksumPolicy;
use bridge::nmea::Reader;
use bridge::state::StateAssembler;

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Catches an allocation creeping into the reader, a parser (ours or the `nmea`
/// crate's), the state assembly, the reference vote (two receivers on two inputs, one
/// drifting; a second talker; three gyros, one biased; more than four references) or
/// the encoders.
#[test]
fn reader_state_and_encoder_do_not_allocate() {
    let input = std::fs::read(format!(
        "{}/tests/data/real_sentences.nmea",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let bad = std::fs::read(format!(
        "{}/tests/data/bad_input.nmea",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    // An IEC 61162-450 datagram (header, TAG block) and a line with garbage before its
    // sentence: the TAG and resynchronisation paths too.
    let content = "s:GP0001,c:1700000000";
    let tagged = format!(
        "UdPbC\0\\{content}*{:02X}\\$HETHS,191.75,A*16\r\nxx$HETHS,191.75,A*16\r\n",
        bridge::nmea::line::checksum(content.as_bytes())
    )
    .into_bytes();
    // Redundant references: per tick, GGA from input 1 (GP, drifting away) and input 0
    // (GP, GN: the data file's receivers), gyros HE, HN, HC (biased) beside the file's
    // GP HDT, and further talkers of each kind (GL; GA, HX, HY beyond four: ignored).
    let mut second = Vec::new();
    let mut first_extra = Vec::new();
    let mut b = SentenceBuf::new();
    for k in 0..10u32 {
        let t = 36_000.0 + f64::from(k);
        let drift = 1e-5 * f64::from(k * k);
        let push = |out: &mut Vec<Vec<u8>>, b: &SentenceBuf| out.push(b.as_bytes().to_vec());
        let mut tick = Vec::new();
        encode_gga(*b"GP", t, 55.7 + drift, 12.6, 12, 0.7, &mut b).unwrap();
        push(&mut tick, &b);
        second.push(tick.concat());
        let mut tick = Vec::new();
        encode_gga(*b"GP", t, 55.7, 12.6 + 1e-7 * f64::from(k), 12, 1.0, &mut b).unwrap();
        push(&mut tick, &b);
        encode_gga(*b"GN", t, 55.7, 12.6, 12, 1.2, &mut b).unwrap();
        push(&mut tick, &b);
        for (talker, deg) in [
            (*b"HE", 10.0),
            (*b"HN", 10.1),
            (*b"HC", 25.0),
            (*b"HX", 9.9),
        ] {
            encode_ths(talker, deg + 0.01 * f64::from(k), &mut b).unwrap();
            push(&mut tick, &b);
        }
        for talker in [*b"GL", *b"GA"] {
            encode_gga(talker, t, 55.7, 12.6, 12, 2.0, &mut b).unwrap();
            push(&mut tick, &b);
        }
        encode_ths(*b"HY", 10.0, &mut b).unwrap();
        push(&mut tick, &b);
        first_extra.push(tick.concat());
    }
    let mut reader_1 = Reader::new(ChecksumPolicy::Require);
    let mut reader = Reader::new(ChecksumPolicy::Require);
    let mut state = StateAssembler::new(BridgeConfig::default(), None, 0);
    let mut enc = CommandEncoder::new(*b"AG", ThrustMap::default());
    let mut n = 0u64;
    let mut tagged_seen = 0u64;
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 0..10u64 {
        reader.feed(&input, &mut |d| {
            state.apply(&d, k * 100_000_000);
            n += 1;
        });
        reader.feed(&bad, &mut |d| state.apply(&d, k * 100_000_000));
        reader.feed(&tagged, &mut |d| {
            state.apply(&d, k * 100_000_000);
            tagged_seen += u64::from(d.tag.is_some());
        });
        reader.finish(&mut |d| state.apply(&d, k * 100_000_000));
        let i = k as usize;
        reader_1.feed(&second[i], &mut |d| {
            state.apply_from(1, &d, k * 100_000_000 + 1)
        });
        reader.feed(&first_extra[i], &mut |d| state.apply(&d, k * 100_000_000));
        let s = state.sample_at(k * 100_000_000, k);
        enc.encode(s.rudder + 0.01, 0.1).unwrap();
        state.note_command(0.01, 0.1);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert!(n >= 200, "{n}");
    assert_eq!(tagged_seen, 10);
    assert_eq!(after - before, 0, "allocations on the per-tick path");
    // The redundant stream reached the references (counted after the measurement).
    let refs = state.references();
    assert_eq!(
        (refs.position.len(), refs.heading.len()),
        (4, 4),
        "{refs:?}"
    );
    assert!(refs
        .position
        .iter()
        .any(|r| r.input == 1 && r.sentences == 10));
    assert!(refs.position_sentences_ignored > 0 && refs.heading_sentences_ignored > 0);
}
