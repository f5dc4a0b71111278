//! The per-tick path allocates nothing: reading bytes (TAG blocks and resynchronisation
//! included) into decoded sentences, applying them to the state, sampling it, and
//! encoding a command.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use bridge::command::CommandEncoder;
use bridge::config::{BridgeConfig, ThrustMap};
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
/// crate's), the state assembly or the encoders.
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
        let s = state.sample_at(k * 100_000_000, k);
        enc.encode(s.rudder + 0.01, 0.1).unwrap();
        state.note_command(0.01, 0.1);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert!(n >= 200, "{n}");
    assert_eq!(tagged_seen, 10);
    assert_eq!(after - before, 0, "allocations on the per-tick path");
}
