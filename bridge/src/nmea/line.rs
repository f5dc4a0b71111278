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
//! * resynchronisation: a line that does not start with a sentence is searched for one at
//!   each later `$`, `!` or `\` (TAG block start), as gpsd's packet lexer skips bytes
//!   until a `$` or `!` starts a packet; the bytes skipped are counted
//!   ([`Frame::skipped`]). The search stops at the first candidate that is a frame, even
//!   a rejected one (bad checksum), so a corrupt sentence is never passed over in favour
//!   of something after it; `$`, `!` and `\` are reserved characters, so a sentence
//!   body containing one is not a sentence;
//! * IEC 61162-450: a line (datagram) starting with the `UdPbC\0` header, and any line
//!   starting with a TAG block `\s:GP0001,c:1700000000*hh\` (as recorders write them),
//!   has its TAG block(s) checked and decoded ([`TagBlock`]) before the sentence; a TAG
//!   block whose checksum is wrong rejects the line (`bad_tag_checksum`);
//! * a sentence longer than [`HARD_MAX_LEN`] characters (not counting a TAG block or
//!   skipped garbage before it) is rejected as `overlong` (82 bytes with CR LF is the
//!   standard's nominal maximum, but some receivers exceed it; the cap of 102 is gpsd's
//!   and the `nmea` crate's);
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
    /// The sentence is longer than the nominal 82 bytes (but within the hard cap).
    pub over_nominal: bool,
    /// The TAG block(s) before the sentence, if any (IEC 61162-450, NMEA 0183 4.x).
    pub tag: Option<TagBlock>,
    /// Bytes of garbage skipped before the sentence or its TAG block (resynchronisation;
    /// an IEC 61162-450 `UdPbC\0` header is not garbage).
    pub skipped: usize,
}

/// The IEC 61162-450 header of a datagram carrying sentences ("UdPbC" and a NUL).
pub const IEC_61162_450_HEADER: &[u8] = b"UdPbC\0";

/// The longest TAG block accepted: characters between its two `\`. Our bound (a TAG
/// block carries a few short parameters; anything longer is taken as garbage).
pub const TAG_MAX_LEN: usize = 80;

/// TAG blocks accepted before one sentence (the standard has one, possibly several
/// parameters in it; some gateways write groups as separate blocks).
pub const TAG_MAX_BLOCKS: usize = 4;

/// A TAG block source identifier (`s:`), e.g. `GP0001` (talker + instance under
/// IEC 61162-450); at most 15 characters, as NMEA 0183 4.10 allows.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SourceId {
    bytes: [u8; 15],
    len: u8,
}

impl SourceId {
    /// The identifier, e.g. `GP0001`.
    pub fn as_str(&self) -> &str {
        // Only printable ASCII is stored (checked when parsed).
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }

    fn new(text: &str) -> Option<Self> {
        let b = text.as_bytes();
        if b.is_empty() || b.len() > 15 || !b.iter().all(|c| c.is_ascii_graphic()) {
            return None;
        }
        let mut bytes = [0u8; 15];
        bytes[..b.len()].copy_from_slice(b);
        Some(Self {
            bytes,
            len: b.len() as u8,
        })
    }
}

impl std::fmt::Debug for SourceId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// What the TAG block(s) before a sentence said (the parameters the bridge reads; the
/// others — `d:`, `g:`, `n:`, `r:`, `t:`, `i:` — are checked for form and ignored).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TagBlock {
    /// `s:` source identifier.
    pub source: Option<SourceId>,
    /// `c:` UNIX time of the reading, in milliseconds. NMEA 0183 4.10 (whose TAG blocks
    /// IEC 61162-450 uses) defines `c:` in seconds; several AIS networks and recorders
    /// write milliseconds (13 digits). A value of 10¹¹ or more is read as milliseconds
    /// (as seconds it would be past the year 5000; below it, as milliseconds, before
    /// 1974), anything smaller as seconds. Not yet used as the reading's source time.
    pub unix_time_ms: Option<u64>,
}

/// `c:` values at or above this are milliseconds, below it seconds (see [`TagBlock`]).
const UNIX_MS_THRESHOLD: u64 = 100_000_000_000;

/// Why framing rejected a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// `*hh` present but not equal to the computed XOR.
    BadChecksum,
    /// A TAG block's `*hh` is not the XOR of the characters between its `\` and `*`.
    BadTagChecksum,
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
///
/// An IEC 61162-450 header is taken off first; then the line is tried at its start and,
/// if no frame starts there, at each later `$`, `!` or `\`. The first candidate that is
/// a frame (accepted, or rejected for its checksum, length, type or a bad TAG block)
/// decides the line. Only a line with no such candidate is malformed.
pub fn classify(line: &[u8], policy: ChecksumPolicy) -> LineClass<'_> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.first() == Some(&b'#') {
        return LineClass::Comment;
    }
    let line = line.strip_prefix(IEC_61162_450_HEADER).unwrap_or(line);
    let mut at = 0;
    while let Some(i) = line[at..]
        .iter()
        .position(|b| matches!(b, b'$' | b'!' | b'\\'))
    {
        let start = at + i;
        match classify_at(&line[start..], policy) {
            None => at = start + 1,
            Some(LineClass::Sentence(f)) => {
                return LineClass::Sentence(Frame {
                    skipped: start,
                    ..f
                })
            }
            Some(other) => return other,
        }
    }
    LineClass::Rejected(Reject::Malformed)
}

/// A line that starts at a `$`, `!` or `\`: TAG blocks (if any), then one sentence.
/// `None` when no frame starts here (look further on).
fn classify_at(line: &[u8], policy: ChecksumPolicy) -> Option<LineClass<'_>> {
    let (tag, sentence) = if line.first() == Some(&b'\\') {
        match tag_blocks(line)? {
            Ok(t) => t,
            Err(r) => return Some(LineClass::Rejected(r)),
        }
    } else {
        (None, line)
    };
    match classify_sentence(sentence, policy) {
        LineClass::Sentence(f) => Some(LineClass::Sentence(Frame { tag, ..f })),
        // After a good TAG block, what follows is that block's sentence, good or bad.
        LineClass::Rejected(Reject::Malformed) if tag.is_none() => None,
        other => Some(other),
    }
}

/// Reads the TAG blocks at the start of `line` (`\…*hh\`, one or more); returns what
/// they said and the rest of the line, which must start with a sentence. `None` when the
/// first `\` has no closing `\` (not a TAG block: garbage); a delimited block with a bad
/// form is malformed, one with a wrong checksum [`Reject::BadTagChecksum`].
#[allow(clippy::type_complexity)]
fn tag_blocks(mut line: &[u8]) -> Option<Result<(Option<TagBlock>, &[u8]), Reject>> {
    let mut tag = TagBlock::default();
    let mut blocks = 0;
    while line.first() == Some(&b'\\') {
        blocks += 1;
        let Some(end) = line[1..].iter().position(|&b| b == b'\\') else {
            // An unclosed first block is not a TAG block; after a good one, malformed.
            return (blocks > 1).then_some(Err(Reject::Malformed));
        };
        let block = &line[1..1 + end];
        line = &line[end + 2..];
        if let Err(r) = tag_block(block, blocks, &mut tag) {
            return Some(Err(r));
        }
    }
    Some(match line.first() {
        Some(b'$' | b'!') => Ok((Some(tag), line)),
        _ => Err(Reject::Malformed),
    })
}

/// One TAG block's text between its `\`: form, checksum, parameters into `tag`.
fn tag_block(block: &[u8], nth: usize, tag: &mut TagBlock) -> Result<(), Reject> {
    if nth > TAG_MAX_BLOCKS || block.len() > TAG_MAX_LEN {
        return Err(Reject::Malformed);
    }
    if !block
        .iter()
        .all(|&b| (0x20..0x7f).contains(&b) && b != b'$' && b != b'!')
    {
        return Err(Reject::Malformed);
    }
    let star = block
        .iter()
        .rposition(|&b| b == b'*')
        .ok_or(Reject::Malformed)?;
    let (content, digits) = (&block[..star], &block[star + 1..]);
    let (Some(hi), Some(lo), 2) = (
        digits.first().copied().and_then(hex_digit),
        digits.get(1).copied().and_then(hex_digit),
        digits.len(),
    ) else {
        return Err(Reject::Malformed);
    };
    if checksum(content) != (hi << 4 | lo) {
        return Err(Reject::BadTagChecksum);
    }
    // Printable ASCII, checked above.
    let content = std::str::from_utf8(content).map_err(|_| Reject::Malformed)?;
    tag_parameters(content, tag)
}

/// The comma-separated `x:value` parameters of one TAG block, into `tag`.
fn tag_parameters(content: &str, tag: &mut TagBlock) -> Result<(), Reject> {
    for p in content.split(',') {
        let b = p.as_bytes();
        if b.len() < 3 || !b[0].is_ascii_lowercase() || b[1] != b':' {
            return Err(Reject::Malformed);
        }
        let value = &p[2..];
        match b[0] {
            b's' => {
                if tag.source.is_some() {
                    return Err(Reject::Malformed);
                }
                tag.source = Some(SourceId::new(value).ok_or(Reject::Malformed)?);
            }
            b'c' => {
                if tag.unix_time_ms.is_some()
                    || value.len() > 13
                    || !value.bytes().all(|c| c.is_ascii_digit())
                {
                    return Err(Reject::Malformed);
                }
                let v: u64 = value.parse().map_err(|_| Reject::Malformed)?;
                tag.unix_time_ms = Some(if v >= UNIX_MS_THRESHOLD { v } else { v * 1000 });
            }
            _ => {}
        }
    }
    Ok(())
}

/// One sentence (`$…` or `!…`) to the end of the line.
fn classify_sentence(line: &[u8], policy: ChecksumPolicy) -> LineClass<'_> {
    if !line
        .iter()
        .skip(1)
        .all(|&b| (0x20..0x7f).contains(&b) && !matches!(b, b'$' | b'!' | b'\\'))
    {
        // Binary bytes, or a reserved start character inside: not one sentence.
        return LineClass::Rejected(Reject::Malformed);
    }
    if line.len() > HARD_MAX_LEN {
        return LineClass::Rejected(Reject::Overlong);
    }
    let Ok(text) = std::str::from_utf8(line) else {
        return LineClass::Rejected(Reject::Malformed);
    };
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
        tag: None,
        skipped: 0,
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
            classify(b"\xff\xfe\x00\x01", ChecksumPolicy::Require),
            LineClass::Rejected(Reject::Malformed)
        );
        // Binary bytes before a `$` are skipped (resynchronisation): what follows is
        // judged on its own, here a truncated sentence.
        assert_eq!(
            classify(b"\xff\xfe$GP", ChecksumPolicy::Require),
            LineClass::Rejected(Reject::MissingChecksum)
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

    /// `\<tag>*hh\` with the checksum computed.
    fn tag(content: &str) -> String {
        format!("\\{content}*{:02X}\\", checksum(content.as_bytes()))
    }

    const GGA: &str = "$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F";

    /// Catches a good sentence lost because garbage came before it on the same line
    /// (a line that did not start with `$` was malformed whole), a corrupt sentence
    /// skipped in favour of a later one, and the skipped bytes not being reported.
    #[test]
    fn a_sentence_after_garbage_is_found_again() {
        for (line, skipped) in [
            (format!("xx{GGA}"), 2),
            (format!("xx$GARBAGE,1,2*00{GGA}"), 17),
            (format!("$GPGGA,12,3{GGA}"), 11),
            (format!("\x00\x7f\u{ff}!!{GGA}"), 6),
            (format!("\\no tag here{GGA}"), 12),
        ] {
            let LineClass::Sentence(f) = classify(line.as_bytes(), ChecksumPolicy::Require) else {
                panic!(
                    "{line:?}: {:?}",
                    classify(line.as_bytes(), ChecksumPolicy::Require)
                )
            };
            assert_eq!(
                (f.body, f.skipped, f.tag),
                (&GGA[1..GGA.len() - 3], skipped, None),
                "{line:?}"
            );
        }
        // A sentence at the start is not "resynchronised".
        let LineClass::Sentence(f) = class(GGA) else {
            panic!()
        };
        assert_eq!(f.skipped, 0);
        // The first frame decides: a bad checksum is not passed over for what follows,
        // and garbage with no frame in it is malformed.
        assert_eq!(
            class("xx$GPROT,35.6,A*4E"),
            LineClass::Rejected(Reject::BadChecksum)
        );
        // Two sentences run together: the first is not one sentence (a `$` inside), the
        // second is found.
        assert!(matches!(
            class("xx$GPROT,35.6,A*4E$GPROT,35.6,A*01"),
            LineClass::Sentence(Frame { skipped: 18, .. })
        ));
        assert_eq!(
            class("xx $ ! \\ garbage"),
            LineClass::Rejected(Reject::Malformed)
        );
    }

    /// Catches IEC 61162-450 datagrams and TAG-block lines not decoding: the `UdPbC\0`
    /// header, the TAG block checksum (XOR between `\` and `*`), `s:` and `c:` (seconds,
    /// or milliseconds when 13 digits), several blocks, and the plain TAG prefix of
    /// recorder files; a wrong TAG checksum rejects the line, whatever follows.
    #[test]
    fn iec_61162_450_tag_blocks_are_checked_and_decoded() {
        let t = tag("s:GP0001,c:1700000000");
        for line in [
            format!("UdPbC\0{t}{GGA}"),
            format!("{t}{GGA}"),
            format!("UdPbC\0{t}{GGA}\r"),
        ] {
            let LineClass::Sentence(f) = classify(line.as_bytes(), ChecksumPolicy::Require) else {
                panic!(
                    "{line:?}: {:?}",
                    classify(line.as_bytes(), ChecksumPolicy::Require)
                )
            };
            let tb = f.tag.expect("tag block");
            assert_eq!(
                tb.source.map(|s| s.as_str().to_owned()).as_deref(),
                Some("GP0001")
            );
            assert_eq!(tb.unix_time_ms, Some(1_700_000_000_000));
            assert_eq!((f.skipped, &f.kind), (0, b"GGA"));
            assert!(
                !f.over_nominal,
                "the TAG block does not count towards the length"
            );
        }
        // Milliseconds, other parameters ignored, two blocks, no `s:`.
        let line = format!(
            "{}{}{GGA}",
            tag("g:1-2-123,c:1700000000123"),
            tag("n:42,d:EI0001")
        );
        let LineClass::Sentence(f) = classify(line.as_bytes(), ChecksumPolicy::Require) else {
            panic!("{line:?}")
        };
        let tb = f.tag.unwrap();
        assert_eq!(
            (tb.source, tb.unix_time_ms),
            (None, Some(1_700_000_000_123))
        );
        // Lower-case checksum digits are fine.
        let good = tag("s:GP0001");
        let lower = good.to_lowercase().replace("s:gp0001", "s:GP0001");
        assert!(matches!(
            classify(format!("{lower}{GGA}").as_bytes(), ChecksumPolicy::Require),
            LineClass::Sentence(_)
        ));
        // Wrong TAG checksum: rejected and counted as such, the good sentence too.
        let bad = "\\s:GP0001,c:1700000000*00\\";
        for line in [format!("UdPbC\0{bad}{GGA}"), format!("{bad}{GGA}")] {
            assert_eq!(
                classify(line.as_bytes(), ChecksumPolicy::Require),
                LineClass::Rejected(Reject::BadTagChecksum)
            );
        }
        // Delimited but bad blocks: no checksum, bad parameters, nothing after the block,
        // a duplicate parameter, a `c:` that is not a number, an overlong source.
        for t in [
            "\\s:GP0001\\".to_string(),
            tag("s"),
            tag("GP0001"),
            tag("s:GP0001,c:17000x0000"),
            tag("s:A,s:B"),
            tag("c:12345678901234"),
            tag("s:ABCDEFGHIJKLMNOP"),
            tag(""),
        ] {
            let line = format!("{t}{GGA}");
            assert_eq!(
                class(&line),
                LineClass::Rejected(Reject::Malformed),
                "{line}"
            );
        }
        assert_eq!(
            class(&tag("s:GP0001")),
            LineClass::Rejected(Reject::Malformed)
        );
        // After a good TAG block, its sentence is judged as it is (no skipping on).
        assert_eq!(
            class(&format!("{t}$GPROT,35.6,A*4E")),
            LineClass::Rejected(Reject::BadChecksum)
        );
        assert_eq!(
            class(&format!("{t}xx{GGA}")),
            LineClass::Rejected(Reject::Malformed)
        );
    }
}
