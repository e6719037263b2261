//! The hit line in the shape MRDs and `beamfix simulate` send it, read without
//! serde (pure): `{"sensor":"R1","emitter":"E-244690000","t_ns":1696328102123456789}`,
//! the fields in any order, `seq` optional, no whitespace, no escapes.
//!
//! serde_json stays the authority on the format. [`scan`] takes only lines it
//! reads exactly as serde_json reads them and returns `None` for anything else
//! (whitespace, an escape, `rssi_dbm`, `null`, a negative or malformed number, a
//! repeated or unknown field), which the decoder then hands to serde_json, errors
//! and all. Decoding a line took 1,940 instructions with serde_json's derive,
//! 1,253 with the first scanner (docs/performance.md, tenth session) and 1,022
//! with this one (eighteenth session), the sensor and emitter lookups included.
//! The tests check that whatever it takes, serde_json reads the same from, and
//! that it takes every line the simulator writes.

use std::borrow::Cow;

use super::WireHit;

/// The hit of `line`, or `None` when the line is not in the plain shape.
///
/// Each field is recognised by its whole head (`"sensor":` and so on) at once,
/// and each value by one scan for its end, rather than byte by byte through a
/// general string reader that returned the name to be matched.
pub(super) fn scan(line: &str) -> Option<WireHit<'_>> {
    let bytes = line.as_bytes();
    if bytes.first() != Some(&b'{') {
        return None;
    }
    let mut s = Scanner { text: line, at: 1 };
    let (mut sensor, mut emitter, mut t_ns, mut seq) = (None, None, None, None);
    loop {
        if sensor.is_none() && s.head(br#""sensor":"#) {
            sensor = Some(s.string()?);
        } else if emitter.is_none() && s.head(br#""emitter":"#) {
            emitter = Some(s.string()?);
        } else if t_ns.is_none() && s.head(br#""t_ns":"#) {
            t_ns = Some(i64::try_from(s.natural()?).ok()?);
        } else if seq.is_none() && s.head(br#""seq":"#) {
            seq = Some(s.natural()?);
        } else {
            // A repeated, unknown or escaped field name, or no name at all.
            return None;
        }
        match bytes.get(s.at)? {
            b',' => s.at += 1,
            b'}' => {
                s.at += 1;
                break;
            }
            _ => return None,
        }
    }
    if s.at != bytes.len() {
        return None;
    }
    Some(WireHit {
        sensor: Cow::Borrowed(sensor?),
        emitter: Cow::Borrowed(emitter?),
        t_ns: t_ns?,
        seq,
        rssi_dbm: None,
    })
}

struct Scanner<'a> {
    text: &'a str,
    /// Byte offset of the next byte to read.
    at: usize,
}

impl<'a> Scanner<'a> {
    /// Whether a field's head (its quoted name and colon) comes next; if so it
    /// is read.
    fn head(&mut self, head: &[u8]) -> bool {
        let found = self.text.as_bytes()[self.at..].starts_with(head);
        if found {
            self.at += head.len();
        }
        found
    }

    /// A string without escapes or control characters (which serde_json would
    /// either unescape or reject), as the text between its quotes.
    fn string(&mut self) -> Option<&'a str> {
        let bytes = self.text.as_bytes();
        if bytes.get(self.at) != Some(&b'"') {
            return None;
        }
        let start = self.at + 1;
        let len = bytes[start..]
            .iter()
            .position(|&b| b == b'"' || b == b'\\' || b < 0x20)?;
        if bytes[start + len] != b'"' {
            return None;
        }
        self.at = start + len + 1;
        // Both ends are at ASCII quotes, so on character boundaries.
        self.text.get(start..start + len)
    }

    /// A non-negative integer as JSON writes one (no leading zero, no fraction,
    /// no exponent), that fits a `u64`.
    fn natural(&mut self) -> Option<u64> {
        /// Digits that cannot overflow a `u64` (whose largest has 20).
        const SAFE_DIGITS: usize = 19;
        let digits = &self.text.as_bytes()[self.at..];
        let mut v: u64 = 0;
        let mut n = 0;
        while let Some(&d) = digits.get(n).filter(|d| d.is_ascii_digit()) {
            let d = u64::from(d - b'0');
            v = if n < SAFE_DIGITS {
                v * 10 + d
            } else {
                v.checked_mul(10)?.checked_add(d)?
            };
            n += 1;
        }
        if n == 0 || (n > 1 && digits[0] == b'0') {
            return None;
        }
        self.at += n;
        Some(v)
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn serde(line: &str) -> Result<WireHit<'_>, serde_json::Error> {
        serde_json::from_str(line)
    }

    fn assert_taken_as_serde_reads_it(line: &str) {
        let scanned = scan(line).unwrap_or_else(|| panic!("not scanned: {line}"));
        assert_eq!(
            Ok(scanned),
            serde(line).map_err(|e| e.to_string()),
            "{line}"
        );
    }

    fn assert_agrees_with_serde(line: &str) {
        if let Some(scanned) = scan(line) {
            let read = serde(line).unwrap_or_else(|e| panic!("serde rejects {line}: {e}"));
            assert_eq!(scanned, read, "{line}");
        }
    }

    #[test]
    fn plain_lines_with_fields_in_any_order_are_scanned_as_serde_reads_them() {
        for line in [
            r#"{"sensor":"R1","emitter":"E-244690000","t_ns":1696328102123456789}"#,
            r#"{"sensor":"R1","emitter":"E-244690000","t_ns":1696328102123456789,"seq":7}"#,
            r#"{"t_ns":0,"seq":18446744073709551615,"emitter":"É-1","sensor":""}"#,
            r#"{"emitter":"E/1","sensor":"R 1","t_ns":9223372036854775807}"#,
        ] {
            assert_taken_as_serde_reads_it(line);
        }
    }

    #[test]
    fn lines_outside_the_plain_shape_are_left_to_serde() {
        for line in [
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"rssi_dbm":-61.5}"#,
            r#"{ "sensor":"R1","emitter":"E","t_ns":1}"#,
            r#"{"sensor":"R\"1","emitter":"E","t_ns":1}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":-1}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":01}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1.0}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1e3}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":9223372036854775808}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"seq":null}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"seq":18446744073709551616}"#,
            r#"{"sensor":"R1","sensor":"R2","emitter":"E","t_ns":1}"#,
            r#"{"sensor":"R1","emitter":"E"}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"x":2}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1} "#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":-0}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"t_ns":2}"#,
            r#"{"sensor":"R1","emitter":"E","t_ns":1,"seq":1,"seq":2}"#,
            r#"{"sensor":"R1","emitter":"E","emitter":"F","t_ns":1}"#,
            "{}",
            "{\"sensor\":\"R\t1\",\"emitter\":\"E\",\"t_ns\":1}",
            r#"{"sensor":"R1","emitter":"E","t_ns":1"#,
            "",
        ] {
            assert_eq!(scan(line), None, "{line}");
        }
    }

    /// A JSON string: plain text as it is, or any text as serde_json writes it
    /// (escapes and all).
    fn json_string() -> impl Strategy<Value = String> {
        prop_oneof![
            "[A-Za-z0-9_\\- ]{0,8}".prop_map(|s| format!("\"{s}\"")),
            any::<String>().prop_map(|s| serde_json::to_string(&s).expect("a string")),
        ]
    }

    /// A JSON number or other value, right for `t_ns` and `seq` or not.
    fn json_number() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<i64>().prop_map(|v| v.to_string()),
            any::<u64>().prop_map(|v| v.to_string()),
            "0[0-9]{1,3}",
            "-?[0-9]{1,3}\\.[0-9]{1,3}",
            "[0-9]{1,3}[eE][0-9]",
            "-0",
            "null",
            Just("18446744073709551616".to_owned()),
        ]
    }

    /// One field of a hit line, with a value right or wrong for it.
    fn field() -> impl Strategy<Value = String> {
        let key = prop::sample::select(vec!["sensor", "emitter", "t_ns", "seq", "rssi_dbm", "x"]);
        let value = prop_oneof![json_string(), json_number()];
        (key, value).prop_map(|(k, v)| format!("\"{k}\":{v}"))
    }

    proptest! {
        #[test]
        fn every_line_the_simulator_writes_is_scanned_as_serde_reads_it(
            sensor in "[ -~]{0,8}",
            emitter in any::<String>(),
            t_ns in 0..=i64::MAX,
            seq in any::<Option<u64>>(),
        ) {
            let hit = crate::records::HitRecord {
                sensor: &sensor,
                emitter: &emitter,
                t_ns,
                seq,
                rssi_dbm: None,
            };
            let line = serde_json::to_string(&hit).expect("a hit line");
            let plain = |s: &str| !s.bytes().any(|b| b < 0x20 || b == b'"' || b == b'\\');
            if plain(&sensor) && plain(&emitter) {
                assert_taken_as_serde_reads_it(&line);
            } else {
                prop_assert_eq!(scan(&line), None, "{}", line);
            }
        }

        #[test]
        fn lines_of_fields_in_any_order_right_or_wrong_are_scanned_only_as_serde_reads_them(
            fields in (
                json_string(),
                json_string(),
                json_number(),
                prop::collection::vec(field(), 0..3),
            )
                .prop_map(|(sensor, emitter, t_ns, extra)| {
                    let mut fields = vec![
                        format!("\"sensor\":{sensor}"),
                        format!("\"emitter\":{emitter}"),
                        format!("\"t_ns\":{t_ns}"),
                    ];
                    fields.extend(extra);
                    fields
                })
                .prop_shuffle(),
        ) {
            assert_agrees_with_serde(&format!("{{{}}}", fields.join(",")));
        }
    }
}
