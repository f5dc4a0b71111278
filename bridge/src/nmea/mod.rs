//! NMEA 0183 in and out: framing ([`line`]), sentence parsers ([`sentences`]), command
//! and sensor-sentence encoders ([`encode`]), the vessel side's ROR/TRC reader
//! ([`orders`]), and the [`Reader`] that turns a byte stream into decoded
//! sentences while counting every line by its outcome.

pub mod encode;
pub mod line;
pub mod orders;
pub mod sentences;

use serde::Serialize;

use line::{ChecksumPolicy, ChecksumState, Line, LineClass, LineSplitter, Reject};
use sentences::{Data, Decoded, SentenceError};

/// Every line read, by outcome. Each line lands in exactly one of `comments`,
/// `accepted`, `bad_checksum`, `bad_tag_checksum`, `missing_checksum`, `malformed`,
/// `overlong`, `unsupported` or `invalid_status`; `over_nominal`, `unchecked`,
/// `resynced`, `skipped_bytes` and `tagged` are extra marks on lines that reached the
/// sentence parsers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counters {
    /// Lines read (blank lines are not counted).
    pub lines: u64,
    /// Sentences parsed into data.
    pub accepted: u64,
    /// Checksum present but wrong.
    pub bad_checksum: u64,
    /// A TAG block's checksum present but wrong (the line is rejected).
    pub bad_tag_checksum: u64,
    /// No checksum, rejected by the policy.
    pub missing_checksum: u64,
    /// Not a sentence, or fields that do not parse or are out of range.
    pub malformed: u64,
    /// Longer than the hard cap.
    pub overlong: u64,
    /// Valid frames of types not read: AIS `!`, proprietary `$P`, other sentence types.
    pub unsupported: u64,
    /// Status, quality or mode field says invalid, or no data in the required fields.
    pub invalid_status: u64,
    /// `#` comment lines.
    pub comments: u64,
    /// Accepted lines longer than the nominal 82 bytes.
    pub over_nominal: u64,
    /// Accepted lines without a checksum (only with [`ChecksumPolicy::AcceptMissing`]).
    pub unchecked: u64,
    /// Lines whose sentence was found after leading garbage (resynchronisation).
    pub resynced: u64,
    /// Garbage bytes skipped before those sentences.
    pub skipped_bytes: u64,
    /// Lines whose sentence came with a TAG block (IEC 61162-450 or a recorder's).
    pub tagged: u64,
}

impl Counters {
    /// The field-by-field sum of two sets of counters (several inputs).
    pub fn plus(&self, o: &Counters) -> Counters {
        Counters {
            lines: self.lines + o.lines,
            accepted: self.accepted + o.accepted,
            bad_checksum: self.bad_checksum + o.bad_checksum,
            bad_tag_checksum: self.bad_tag_checksum + o.bad_tag_checksum,
            missing_checksum: self.missing_checksum + o.missing_checksum,
            malformed: self.malformed + o.malformed,
            overlong: self.overlong + o.overlong,
            unsupported: self.unsupported + o.unsupported,
            invalid_status: self.invalid_status + o.invalid_status,
            comments: self.comments + o.comments,
            over_nominal: self.over_nominal + o.over_nominal,
            unchecked: self.unchecked + o.unchecked,
            resynced: self.resynced + o.resynced,
            skipped_bytes: self.skipped_bytes + o.skipped_bytes,
            tagged: self.tagged + o.tagged,
        }
    }

    /// Sum of the exclusive outcomes; equals `lines` (an invariant the tests check).
    pub fn outcomes(&self) -> u64 {
        self.comments
            + self.accepted
            + self.bad_checksum
            + self.bad_tag_checksum
            + self.missing_checksum
            + self.malformed
            + self.overlong
            + self.unsupported
            + self.invalid_status
    }
}

/// One-time notices for the operator (printed once by the caller, outside any hot path).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// An HDG sentence arrived and no magnetic variation is known (neither in HDG nor
    /// RMC): the heading is magnetic + deviation only, and is flagged degraded.
    NoMagneticVariation,
}

impl Notice {
    /// The notice's text for the operator.
    pub fn text(self) -> &'static str {
        match self {
            Notice::NoMagneticVariation => {
                "HDG received but no magnetic variation is known (neither in HDG nor RMC): \
                 heading = magnetic + deviation, flagged degraded"
            }
        }
    }
}

/// Byte stream → decoded sentences, with counters. No allocation per line.
#[derive(Default)]
pub struct Reader {
    splitter: LineSplitter,
    policy: ChecksumPolicy,
    counters: Counters,
    variation_known: bool,
    warned_no_variation: bool,
    pending_notice: Option<Notice>,
}

impl Reader {
    /// A reader with the given missing-checksum policy.
    pub fn new(policy: ChecksumPolicy) -> Self {
        Self {
            policy,
            ..Self::default()
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// A notice to show once, if one is due.
    pub fn take_notice(&mut self) -> Option<Notice> {
        self.pending_notice.take()
    }

    /// Feeds bytes; calls `on_decoded` for every accepted sentence.
    pub fn feed(&mut self, bytes: &[u8], on_decoded: &mut impl FnMut(Decoded)) {
        let mut splitter = std::mem::take(&mut self.splitter);
        splitter.feed(bytes, &mut |l| self.line(l, on_decoded));
        self.splitter = splitter;
    }

    /// Ends the stream or datagram: a partial last line is processed as a line.
    pub fn finish(&mut self, on_decoded: &mut impl FnMut(Decoded)) {
        let mut splitter = std::mem::take(&mut self.splitter);
        splitter.finish(&mut |l| self.line(l, on_decoded));
        self.splitter = splitter;
    }

    /// Processes one line (without its line end) and returns what it decoded to.
    pub fn line_outcome(&mut self, line: &[u8]) -> Option<Decoded> {
        let mut out = None;
        self.line(Line::Text(line), &mut |d| out = Some(d));
        out
    }

    fn line(&mut self, line: Line<'_>, on_decoded: &mut impl FnMut(Decoded)) {
        let c = &mut self.counters;
        c.lines += 1;
        let text = match line {
            Line::Overlong => {
                c.overlong += 1;
                return;
            }
            Line::Text(t) => t,
        };
        let frame = match line::classify(text, self.policy) {
            LineClass::Comment => {
                c.comments += 1;
                return;
            }
            LineClass::Rejected(r) => {
                match r {
                    Reject::BadChecksum => c.bad_checksum += 1,
                    Reject::BadTagChecksum => c.bad_tag_checksum += 1,
                    Reject::MissingChecksum => c.missing_checksum += 1,
                    Reject::Malformed => c.malformed += 1,
                    Reject::Overlong => c.overlong += 1,
                    Reject::Unsupported => c.unsupported += 1,
                }
                return;
            }
            LineClass::Sentence(f) => f,
        };
        // Marks, whatever the parsers say of the sentence.
        c.resynced += u64::from(frame.skipped > 0);
        c.skipped_bytes += frame.skipped as u64;
        c.tagged += u64::from(frame.tag.is_some());
        match sentences::parse(&frame) {
            Ok(d) => {
                c.accepted += 1;
                c.over_nominal += u64::from(frame.over_nominal);
                c.unchecked += u64::from(frame.checksum == ChecksumState::Missing);
                match d.data {
                    Data::Fix {
                        variation_deg: Some(_),
                        ..
                    }
                    | Data::MagneticHeading {
                        variation_deg: Some(_),
                        ..
                    } => self.variation_known = true,
                    Data::MagneticHeading { .. }
                        if !self.variation_known && !self.warned_no_variation =>
                    {
                        self.warned_no_variation = true;
                        self.pending_notice = Some(Notice::NoMagneticVariation);
                    }
                    _ => {}
                }
                on_decoded(d);
            }
            Err(SentenceError::Unsupported) => c.unsupported += 1,
            Err(SentenceError::Malformed) => c.malformed += 1,
            Err(SentenceError::InvalidStatus) => c.invalid_status += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a line counted twice or not at all, and the one-time HDG notice firing
    /// more than once.
    #[test]
    fn every_line_lands_in_one_category() {
        let mut r = Reader::new(ChecksumPolicy::Require);
        let mut n = 0;
        let input = b"# c\n$GPROT,35.6,A*01\r\n$GPROT,35.6,A*00\n$GPROT,35.6,A\nxx\n\
            $HCHDG,98.3,0.0,E,,*1B\n$HCHDG,98.3,0.0,E,,*1b\n$GPZZZ,1*50\n$HEROT,1.0,V*3D\n$GPRO";
        r.feed(input, &mut |_| n += 1);
        r.finish(&mut |_| n += 1);
        let c = r.counters();
        assert_eq!(c.lines, 10, "{c:?}");
        assert_eq!(c.outcomes(), c.lines, "{c:?}");
        assert_eq!(
            (c.comments, c.accepted, c.bad_checksum, c.missing_checksum),
            (1, 3, 1, 2),
            "{c:?}"
        );
        assert_eq!((c.malformed, c.unsupported, c.invalid_status), (1, 1, 1));
        assert_eq!(n, 3);
        assert_eq!(r.take_notice(), Some(Notice::NoMagneticVariation));
        assert_eq!(r.take_notice(), None);
    }

    /// Catches resynchronised and TAG-block lines not being counted (or counted twice),
    /// a bad TAG checksum not landing in its own category, and the TAG block's source
    /// and time not reaching the decoded sentence.
    #[test]
    fn resync_and_tag_blocks_are_counted_and_exposed() {
        let gga = "$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F";
        let content = "s:GP0001,c:1700000000";
        let tag = format!("\\{content}*{:02X}\\", line::checksum(content.as_bytes()));
        let mut input = Vec::new();
        input.extend_from_slice(format!("xx{gga}\r\n").as_bytes());
        input.extend_from_slice(format!("UdPbC\0{tag}{gga}\r\n").as_bytes());
        input.extend_from_slice(format!("{tag}{gga}\r\n").as_bytes());
        input.extend_from_slice(format!("\\{content}*00\\{gga}\r\n").as_bytes());
        let mut r = Reader::new(ChecksumPolicy::Require);
        let mut out = Vec::new();
        r.feed(&input, &mut |d| out.push(d));
        r.finish(&mut |d| out.push(d));
        let c = r.counters();
        assert_eq!(c.outcomes(), c.lines, "{c:?}");
        assert_eq!(
            (c.lines, c.accepted, c.bad_tag_checksum),
            (4, 3, 1),
            "{c:?}"
        );
        assert_eq!((c.resynced, c.skipped_bytes, c.tagged), (1, 2, 2), "{c:?}");
        assert_eq!(out[0].tag, None);
        for d in &out[1..] {
            let t = d.tag.expect("tag");
            assert_eq!(
                t.source.map(|s| s.as_str().to_owned()).as_deref(),
                Some("GP0001")
            );
            assert_eq!(t.unix_time_ms, Some(1_700_000_000_000));
            assert_eq!(d.utc_s, out[0].utc_s);
        }
    }
}
