//! NMEA 0183 framing: splitting a byte stream into lines and classifying one line.
//!
//! A sentence is `$` + address (talker 2 + type 3) + `,` + fields + `*` + two hex digits
//! (the XOR of every byte between `$` and `*`), ended by CR LF. This module knows nothing
//! of what the fields mean; it only decides whether a line is a checksummed sentence we
//! may parse, and why not otherwise:
//!
//! * talker-agnostic: any two upper-case letters (GP, GN, HE, SD, II, …);
//! * checksum verified, upper- or lower-case hex; a line without `*hh` is handled by
//!   [`ChecksumPolicy`] (default: rejected and counted as `missing_checksum`);
//! * CR LF, LF or CR alone end a line; blank lines are skipped and not counted;
//! * `#` starts a comment line; `!` (AIS encapsulation) and proprietary `$P…` sentences
//!   are counted as unsupported;
//! * a line longer than [`HARD_MAX_LEN`] characters is rejected as `overlong` (82 bytes
//!   with CR LF is the standard's nominal maximum, but some receivers exceed it; the cap
//!   of 102 is gpsd's and the `nmea` crate's);
//! * anything else that does not fit (binary bytes, truncated lines) is `malformed`.

/// The standard's maximum: 82 bytes including `$` and CR LF, i.e. 80 characters here.
pub const NOMINAL_MAX_LEN: usize = 80;

/// The longest line accepted (characters, without the line end), as in gpsd and the
/// `nmea` crate; longer lines are rejected as overlong.
pub const HARD_MAX_LEN: usize = 102;

/// Bytes the splitter buffers for one line; anything longer is overlong without being kept.
const BUFFER_LEN: usize = 256;

/// What to do with a sentence that has no `*hh` checksum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChecksumPolicy {
    /// Reject it (counted as `missing_checksum`): nothing unverifiable reaches the state.
    #[default]
    Require,
    /// Accept it (counted as `unchecked` on top of its outcome), for old talkers.
    AcceptMissing,
}

/// Whether the checksum of an accepted frame was verified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChecksumState {
    /// Present and equal to the XOR of the sentence.
    Verified,
    /// Absent, accepted by [`ChecksumPolicy::AcceptMissing`].
    Missing,
}

/// A line that passed framing: a checksummed (or policy-accepted) standard sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Talker identifier, e.g. `GP`, `HE`.
    pub talker: [u8; 2],
    /// Sentence formatter, e.g. `GGA`.
    pub kind: [u8; 3],
    /// Everything between `$` and `*` (or the end): `GPGGA,…`.
    pub body: &'a str,
    /// The fields after the address: the part of `body` after its first comma.
    pub fields: &'a str,
    /// Whether the checksum was verified.
    pub checksum: ChecksumState,
    /// The line is longer than the nominal 82 bytes (but within the hard cap).
    pub over_nominal: bool,
}

/// Why framing rejected a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// `*hh` present but not equal to the computed XOR.
    BadChecksum,
    /// No `*hh` and the policy requires one.
    MissingChecksum,
    /// Not a sentence: no `$`, bad address, non-ASCII bytes, bad checksum digits.
    Malformed,
    /// Longer than [`HARD_MAX_LEN`].
    Overlong,
    /// A valid frame of a kind we do not read: AIS `!…`, proprietary `$P…`.
    Unsupported,
}

/// The classification of one line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineClass<'a> {
    /// A `#` comment.
    Comment,
    /// A sentence to parse.
    Sentence(Frame<'a>),
    /// Rejected by framing.
    Rejected(Reject),
}

/// The address of the project's proprietary link timestamp sentence.
pub const PDPTS: &str = "PDPTS";

/// XOR of the bytes (the NMEA checksum of the text between `$` and `*`).
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0, |c, b| c ^ b)
}

fn hex_digit(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        b'a'..=b'f' => Some(b - b'a' + 10),
        _ => None,
    }
}

/// Classifies one line (without its line end; a trailing CR is tolerated).
pub fn classify(line: &[u8], policy: ChecksumPolicy) -> LineClass<'_> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.first() == Some(&b'#') {
        return LineClass::Comment;
    }
    if line.len() > HARD_MAX_LEN {
        return LineClass::Rejected(Reject::Overlong);
    }
    let Ok(text) = std::str::from_utf8(line) else {
        return LineClass::Rejected(Reject::Malformed);
    };
    if !text.bytes().all(|b| (0x20..0x7f).contains(&b)) {
        return LineClass::Rejected(Reject::Malformed);
    }
    let Some(start) = text.as_bytes().first().copied() else {
        return LineClass::Rejected(Reject::Malformed);
    };
    if start != b'$' && start != b'!' {
        return LineClass::Rejected(Reject::Malformed);
    }
    let rest = &text[1..];
    let (body, checksum_state) = match rest.rfind('*') {
        Some(star) => {
            let digits = &rest.as_bytes()[star + 1..];
            let (Some(hi), Some(lo)) = (
                digits.first().copied().and_then(hex_digit),
                digits.get(1).copied().and_then(hex_digit),
            ) else {
                return LineClass::Rejected(Reject::Malformed);
            };
            if digits.len() != 2 {
                return LineClass::Rejected(Reject::Malformed);
            }
            let body = &rest[..star];
            if checksum(body.as_bytes()) != (hi << 4 | lo) {
                return LineClass::Rejected(Reject::BadChecksum);
            }
            (body, ChecksumState::Verified)
        }
        None => match policy {
            ChecksumPolicy::Require => return LineClass::Rejected(Reject::MissingChecksum),
            ChecksumPolicy::AcceptMissing => (rest, ChecksumState::Missing),
        },
    };
    if start == b'!' {
        return LineClass::Rejected(Reject::Unsupported);
    }
    let (address, fields) = match body.find(',') {
        Some(comma) => (&body[..comma], &body[comma + 1..]),
        None => (body, ""),
    };
    // Proprietary sentences are not read, except the project's own link timestamp
    // (`$PDPTS`, see `encode::encode_pdpts`), framed as talker `PD`, formatter `PTS`.
    if address.starts_with('P') && address != PDPTS {
        return LineClass::Rejected(Reject::Unsupported);
    }
    let a = address.as_bytes();
    if a.len() != 5 || !a.iter().all(u8::is_ascii_uppercase) {
        return LineClass::Rejected(Reject::Malformed);
    }
    LineClass::Sentence(Frame {
        talker: [a[0], a[1]],
        kind: [a[2], a[3], a[4]],
        body,
        fields,
        checksum: checksum_state,
        over_nominal: line.len() > NOMINAL_MAX_LEN,
    })
}

/// One line handed out by the [`LineSplitter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line<'a> {
    /// The line's bytes, without the line end.
    Text(&'a [u8]),
    /// The line was longer than the splitter's buffer and was dropped while reading.
    Overlong,
}

/// Splits a byte stream (file chunks, TCP segments, UDP datagrams) into lines, with a
/// fixed buffer: no allocation, whatever the input.
pub struct LineSplitter {
    buf: [u8; BUFFER_LEN],
    len: usize,
    overflowed: bool,
}

impl Default for LineSplitter {
    fn default() -> Self {
        Self::new()
    }
}

impl LineSplitter {
    /// An empty splitter.
    pub fn new() -> Self {
        Self {
            buf: [0; BUFFER_LEN],
            len: 0,
            overflowed: false,
        }
    }

    /// Feeds bytes; calls `on_line` for every complete line. A partial last line stays
    /// buffered until more bytes or [`LineSplitter::finish`].
    pub fn feed(&mut self, bytes: &[u8], on_line: &mut impl FnMut(Line<'_>)) {
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                self.end_line(on_line);
            } else if self.overflowed {
                // Skip the rest of an overlong line.
            } else if self.len < BUFFER_LEN {
                self.buf[self.len] = b;
                self.len += 1;
            } else {
                self.overflowed = true;
                self.len = 0;
            }
        }
    }

    /// Ends the current line (end of stream, end of a datagram): a truncated last line
    /// is handed out like any other, and fails framing if it is incomplete.
    pub fn finish(&mut self, on_line: &mut impl FnMut(Line<'_>)) {
        self.end_line(on_line);
    }

    fn end_line(&mut self, on_line: &mut impl FnMut(Line<'_>)) {
        if self.overflowed {
            on_line(Line::Overlong);
        } else if self.len > 0 {
            on_line(Line::Text(&self.buf[..self.len]));
        }
        self.len = 0;
        self.overflowed = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn class(s: &str) -> LineClass<'_> {
        classify(s.as_bytes(), ChecksumPolicy::Require)
    }

    /// Catches a wrong checksum computation or a case-sensitive hex comparison.
    #[test]
    fn checksum_verified_in_upper_and_lower_case() {
        // Real compass output quoted by a public NMEA logger's README (HDG).
        assert!(matches!(
            class("$HCHDG,21.8,0.0,E,0.0,W*6B"),
            LineClass::Sentence(_)
        ));
        assert!(matches!(
            class("$HCHDG,21.8,0.0,E,0.0,W*6b"),
            LineClass::Sentence(_)
        ));
        assert_eq!(
            class("$HCHDG,21.8,0.0,E,0.0,W*6C"),
            LineClass::Rejected(Reject::BadChecksum)
        );
        // The ROT example printed in Trimble's receiver manuals: its checksum is wrong
        // (the XOR of `GPROT,35.6,A` is 0x01), so it must be rejected.
        assert_eq!(
            class("$GPROT,35.6,A*4E"),
            LineClass::Rejected(Reject::BadChecksum)
        );
        assert_eq!(
            class("$GPROT,35.6,A*0G"),
            LineClass::Rejected(Reject::Malformed)
        );
        assert_eq!(
            class("$GPROT,35.6,A*0"),
            LineClass::Rejected(Reject::Malformed)
        );
        assert_eq!(
            class("$GPROT,35.6,A*011"),
            LineClass::Rejected(Reject::Malformed)
        );
    }

    /// Catches the frame's address split (talker/type) going wrong, and CR handling.
    #[test]
    fn address_is_split_into_talker_and_type() {
        let LineClass::Sentence(f) = class("$GPROT,35.6,A*01\r") else {
            panic!("not a sentence")
        };
        assert_eq!((&f.talker, &f.kind), (b"GP", b"ROT"));
        assert_eq!((f.body, f.fields), ("GPROT,35.6,A", "35.6,A"));
        assert_eq!(f.checksum, ChecksumState::Verified);
        assert!(!f.over_nominal);
    }

    /// Catches a missing-checksum policy that is ignored in either direction.
    #[test]
    fn missing_checksum_follows_the_policy() {
        assert_eq!(
            class("$GPROT,35.6,A"),
            LineClass::Rejected(Reject::MissingChecksum)
        );
        let LineClass::Sentence(f) = classify(b"$GPROT,35.6,A", ChecksumPolicy::AcceptMissing)
        else {
            panic!("not accepted")
        };
        assert_eq!(f.checksum, ChecksumState::Missing);
    }

    /// Catches comments, AIS, proprietary and garbage lines being treated as sentences.
    #[test]
    fn non_sentences_are_classified() {
        assert_eq!(class("# a comment"), LineClass::Comment);
        // AIS example (gpsd AIVDM documentation).
        assert_eq!(
            class("!AIVDM,1,1,,B,177KQJ5000G?tO`K>RA1wUbN0TKH,0*5C"),
            LineClass::Rejected(Reject::Unsupported)
        );
        let p = "$PGRMZ,246,f,3";
        let line = format!("${}*{:02X}", &p[1..], checksum(&p.as_bytes()[1..]));
        assert_eq!(class(&line), LineClass::Rejected(Reject::Unsupported));
        assert_eq!(
            classify(b"\xff\xfe$GP", ChecksumPolicy::Require),
            LineClass::Rejected(Reject::Malformed)
        );
        assert_eq!(
            class("GPROT,35.6,A*4E"),
            LineClass::Rejected(Reject::Malformed)
        );
        let long = format!("$GPTXT,{}", "A".repeat(200));
        assert_eq!(class(&long), LineClass::Rejected(Reject::Overlong));
    }

    /// Catches lines split at the wrong place, a lost partial line across chunks, and an
    /// overlong line leaking its tail as a new line.
    #[test]
    fn splitter_handles_chunks_line_ends_and_overlong_lines() {
        let mut s = LineSplitter::new();
        let mut out: Vec<String> = Vec::new();
        let mut push = |l: Line<'_>| {
            out.push(match l {
                Line::Text(t) => String::from_utf8_lossy(t).into_owned(),
                Line::Overlong => "<overlong>".into(),
            })
        };
        s.feed(b"$A*00\r\n$B", &mut push);
        s.feed(b"C*00\n\n", &mut push);
        s.feed(&[b'x'; 300], &mut push);
        s.feed(b"\r$D*00", &mut push);
        s.finish(&mut push);
        assert_eq!(out, ["$A*00", "$BC*00", "<overlong>", "$D*00"]);
    }
}
