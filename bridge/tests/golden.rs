//! Golden tests: real sentences (sources in the data files' headers) decode to the values
//! they carry, and bad or awkward input is counted in the right category.

use bridge::nmea::line::ChecksumPolicy;
use bridge::nmea::sentences::{Data, Decoded, HeadingSource, SentenceKind};
use bridge::nmea::{Counters, Reader};

fn data_file(name: &str) -> Vec<u8> {
    std::fs::read(format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn decode_all(bytes: &[u8], policy: ChecksumPolicy) -> (Vec<Decoded>, Counters) {
    let mut r = Reader::new(policy);
    let mut out = Vec::new();
    r.feed(bytes, &mut |d| out.push(d));
    r.finish(&mut |d| out.push(d));
    (out, r.counters())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

fn fix_of(d: &Decoded) -> (f64, f64, bool) {
    match d.data {
        Data::Fix {
            lat_deg,
            lon_deg,
            degraded,
            ..
        } => (lat_deg, lon_deg, degraded),
        other => panic!("not a fix: {other:?}"),
    }
}

/// Catches any real sentence of a supported type being rejected (checksum, framing or
/// parser regressions) and talker names being lost.
#[test]
fn every_real_sentence_is_accepted() {
    let (out, c) = decode_all(&data_file("real_sentences.nmea"), ChecksumPolicy::Require);
    // 21 sentences; IIVHW has neither knots nor km/h: the log had no speed (invalid).
    assert_eq!((c.accepted, c.invalid_status), (20, 1), "{c:?}");
    assert_eq!(c.lines, c.comments + 21, "{c:?}");
    let names: Vec<String> = out.iter().map(|d| d.name()).collect();
    assert_eq!(
        names,
        [
            "GNGGA", "GNGLL", "GNRMC", "GNGGA", "GNRMC", "GPGNS", "GPRMC", "GPHDT", "GPVHW",
            "GPVTG", "GPGLL", "HETHS", "IIVBW", "HETHS", "HEHDT", "HCHDG", "HCHDG", "TIROT",
            "IIRSA", "IIRSA"
        ]
    );
}

/// Catches wrong values from the `nmea` crate's position parsers or our handling of
/// them: degrees + minutes, hemispheres, UTC time, RMC speed/course/variation signs.
#[test]
fn positions_carry_their_values() {
    let (out, _) = decode_all(&data_file("real_sentences.nmea"), ChecksumPolicy::Require);
    // GNGGA 201153.000 5543.5012 N 01221.2129 E.
    let (lat, lon, degraded) = fix_of(&out[0]);
    assert!(close(lat, 55.0 + 43.5012 / 60.0) && close(lon, 12.0 + 21.2129 / 60.0));
    assert!(!degraded);
    assert!(close(
        out[0].utc_s.unwrap(),
        20.0 * 3600.0 + 11.0 * 60.0 + 53.0
    ));
    // GPGNS 3333.4268304 N 11153.3538273 W, mode D.
    let (lat, lon, _) = fix_of(&out[5]);
    assert!(close(lat, 33.0 + 33.4268304 / 60.0) && close(lon, -(111.0 + 53.3538273 / 60.0)));
    // GPRMC 4916.45 N 12311.12 W, 0.5 kn, 54.7°, variation 20.3° E.
    match out[6].data {
        Data::Fix {
            lat_deg,
            lon_deg,
            sog_kn,
            cog_deg,
            variation_deg,
            ..
        } => {
            assert!(close(lat_deg, 49.0 + 16.45 / 60.0) && close(lon_deg, -(123.0 + 11.12 / 60.0)));
            assert!(close(sog_kn.unwrap(), 0.5) && (cog_deg.unwrap() - 54.7).abs() < 1e-4);
            assert!((variation_deg.unwrap() - 20.3).abs() < 1e-4);
        }
        other => panic!("{other:?}"),
    }
    // GPGLL 4202.8367 N 12416.0404 W.
    let (lat, lon, _) = fix_of(&out[10]);
    assert!(close(lat, 42.0 + 2.8367 / 60.0) && close(lon, -(124.0 + 16.0404 / 60.0)));
}

/// Catches heading, rate, speed and rudder sentences decoding to wrong numbers, signs or
/// sources (THS vs HDT), and HDG deviation/variation signs.
#[test]
fn headings_rates_speeds_and_rudder_carry_their_values() {
    let (out, _) = decode_all(&data_file("real_sentences.nmea"), ChecksumPolicy::Require);
    let by_name = |i: usize| out[i].data;
    assert!(
        matches!(by_name(7), Data::Heading { true_deg, source: HeadingSource::Hdt, .. } if (true_deg - 274.07).abs() < 1e-4)
    );
    assert!(matches!(by_name(8), Data::WaterSpeed { stw_kn } if close(stw_kn, 10.5)));
    assert!(
        matches!(by_name(9), Data::CourseOverGround { sog_kn: Some(s), cog_deg: Some(c) } if s == 0.0 && c == 0.0)
    );
    assert!(
        matches!(by_name(11), Data::Heading { true_deg, source: HeadingSource::Ths, degraded: false } if true_deg == 327.0)
    );
    // IIVBW: water status V, ground −0/−0.01 A.
    assert!(
        matches!(by_name(12), Data::BodySpeeds { water_kn: None, ground_kn: Some((l, t)) } if l == 0.0 && close(t, -0.01))
    );
    assert!(
        matches!(by_name(13), Data::Heading { true_deg, source: HeadingSource::Ths, .. } if close(true_deg, 191.75))
    );
    assert!(
        matches!(by_name(14), Data::Heading { true_deg, source: HeadingSource::Hdt, .. } if close(true_deg, 41.87))
    );
    assert!(
        matches!(by_name(15), Data::MagneticHeading { magnetic_deg, deviation_deg: Some(d), variation_deg: Some(v) } if close(magnetic_deg, 98.3) && d == 0.0 && close(v, -12.6))
    );
    assert!(
        matches!(by_name(16), Data::MagneticHeading { deviation_deg: None, variation_deg: Some(v), .. } if close(v, -7.1))
    );
    assert!(matches!(by_name(17), Data::RateOfTurn { deg_per_min } if close(deg_per_min, -0.3)));
    assert!(
        matches!(by_name(18), Data::Rudder { starboard_deg: Some(s), port_deg: None } if close(s, 10.5))
    );
    assert!(
        matches!(by_name(19), Data::Rudder { starboard_deg: Some(s), port_deg: None } if s == 9.0)
    );
    assert_eq!(out[17].kind, SentenceKind::Rot);
}

/// Catches any bad-input line landing in the wrong category (or in none): the expected
/// counts are the ones annotated line by line in `bad_input.nmea`.
#[test]
fn bad_input_is_counted_by_category() {
    let (out, c) = decode_all(&data_file("bad_input.nmea"), ChecksumPolicy::Require);
    assert_eq!(c.outcomes(), c.lines, "{c:?}");
    assert_eq!(c.invalid_status, 3 + 4 + 1, "{c:?}");
    assert_eq!(c.bad_checksum, 1, "{c:?}");
    assert_eq!(c.unsupported, 3, "{c:?}");
    assert_eq!(c.accepted, 3, "{c:?}");
    assert_eq!(c.over_nominal, 1, "{c:?}");
    assert_eq!(c.missing_checksum, 2, "{c:?}");
    assert_eq!(c.overlong, 1, "{c:?}");
    assert_eq!(c.malformed, 5, "{c:?}");
    assert_eq!(c.unchecked, 0);
    assert_eq!(out.len(), 3);
    // With the permissive policy the HDT without checksum is accepted, and the truncated
    // GGA fails on its own (no fix quality: invalid).
    let (_, c) = decode_all(&data_file("bad_input.nmea"), ChecksumPolicy::AcceptMissing);
    assert_eq!(
        (c.accepted, c.unchecked, c.missing_checksum),
        (4, 1, 0),
        "{c:?}"
    );
}

/// Catches a receiver's "no fix" output reaching the state: every position sentence of
/// the u-blox start-up recording says invalid; only its ZDA (the receiver's clock,
/// 2018-09-12 18:16:04 UTC, which the bridge's clock uses) is accepted.
#[test]
fn ublox_without_fix_gives_no_position() {
    let (out, c) = decode_all(&data_file("ublox_no_fix.nmea"), ChecksumPolicy::Require);
    assert_eq!(out.len(), 1, "{out:?}");
    assert_eq!(out[0].utc_s, Some(18.0 * 3600.0 + 16.0 * 60.0 + 4.0));
    assert_eq!(
        out[0].data,
        bridge::nmea::sentences::Data::Time {
            date: Some((12, 9, 2018))
        }
    );
    assert_eq!(c.invalid_status, 7, "{c:?}");
    assert_eq!(c.unsupported, 28, "{c:?}");
    assert_eq!(c.lines, c.comments + 36);
}

/// `\content*hh\` with its checksum.
fn tag_block(content: &str) -> String {
    format!(
        "\\{content}*{:02X}\\",
        bridge::nmea::line::checksum(content.as_bytes())
    )
}

/// Catches IEC 61162-450 datagrams not decoding through the public reader as the UDP
/// source feeds them (one `feed` + `finish` per datagram): two sentences each behind
/// its TAG block after one `UdPbC\0` header, a recorder line with a plain TAG prefix,
/// a datagram whose TAG checksum is wrong (rejected and counted, its good sentence
/// too), and one with garbage before its sentence (found again, garbage counted).
#[test]
fn iec_61162_450_datagrams_decode_with_their_tag_blocks() {
    let gga = "$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F";
    let ths = "$HETHS,191.75,A*16";
    let datagrams = [
        format!(
            "UdPbC\0{}{gga}\r\n{}{ths}\r\n",
            tag_block("s:GP0001,n:1,c:1700000000"),
            tag_block("s:HE0002,n:2,c:1700000000")
        ),
        format!("{}{gga}\r\n", tag_block("s:GP0001,c:1700000000250")),
        format!("UdPbC\0\\s:GP0001,c:1700000000*00\\{gga}\r\n"),
        format!("UdPbC\0\x01\x02zz{ths}\r\n"),
    ];
    let mut r = Reader::new(ChecksumPolicy::Require);
    let mut out = Vec::new();
    for d in &datagrams {
        r.feed(d.as_bytes(), &mut |x| out.push(x));
        r.finish(&mut |x| out.push(x));
    }
    let c = r.counters();
    assert_eq!(c.outcomes(), c.lines, "{c:?}");
    assert_eq!(
        (c.lines, c.accepted, c.bad_tag_checksum),
        (5, 4, 1),
        "{c:?}"
    );
    assert_eq!((c.tagged, c.resynced, c.skipped_bytes), (3, 1, 4), "{c:?}");
    let tags: Vec<(Option<String>, Option<u64>)> = out
        .iter()
        .map(|d| {
            d.tag.map_or((None, None), |t| {
                (t.source.map(|s| s.as_str().to_owned()), t.unix_time_ms)
            })
        })
        .collect();
    assert_eq!(
        tags,
        [
            (Some("GP0001".into()), Some(1_700_000_000_000)),
            (Some("HE0002".into()), Some(1_700_000_000_000)),
            (Some("GP0001".into()), Some(1_700_000_000_250)),
            (None, None),
        ]
    );
    assert_eq!(out[1].kind, SentenceKind::Ths);
    let (lat, lon, _) = fix_of(&out[0]);
    assert!(close(lat, 55.0 + 43.5012 / 60.0) && close(lon, 12.0 + 21.2129 / 60.0));
}
