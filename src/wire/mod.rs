//! Bytes to hits (pure): the NDJSON hit format of `docs/protocol.md`.
//!
//! `{"sensor":"R1","emitter":"E-244690000","t_ns":1696328102123456789}` with
//! optional `seq` and `rssi_dbm`. Decoding borrows from the input line and resolves
//! the sensor id against the network, so an accepted hit is valid by construction.

use std::borrow::Cow;

use serde::Deserialize;

use crate::config::Network;
use crate::model::{EmitterId, FastSet, Hit};

mod scan;

/// Longest accepted hit line, bytes; a real one is under 120.
pub const MAX_LINE_BYTES: usize = 1024;
/// Longest accepted emitter id, bytes.
pub const MAX_EMITTER_ID_BYTES: usize = 64;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("line of {len} bytes exceeds the {max}-byte limit")]
    TooLong { len: usize, max: usize },
    #[error("line is not UTF-8")]
    NotUtf8,
    #[error("malformed hit: {0}")]
    Malformed(String),
    #[error("unknown sensor {0:?}")]
    UnknownSensor(String),
    #[error("invalid emitter id (empty, longer than {MAX_EMITTER_ID_BYTES} bytes, or control characters)")]
    BadEmitter,
    #[error("rssi_dbm is not a finite number")]
    BadRssi,
}

impl WireError {
    /// A short, fixed label for metrics.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::TooLong { .. } => "too_long",
            Self::NotUtf8 => "not_utf8",
            Self::Malformed(_) => "malformed",
            Self::UnknownSensor(_) => "unknown_sensor",
            Self::BadEmitter => "bad_emitter",
            Self::BadRssi => "bad_rssi",
        }
    }
}

#[derive(Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireHit<'a> {
    #[serde(borrow)]
    sensor: Cow<'a, str>,
    #[serde(borrow)]
    emitter: Cow<'a, str>,
    t_ns: i64,
    #[serde(default)]
    seq: Option<u64>,
    #[serde(default)]
    rssi_dbm: Option<f64>,
}

/// Decodes hit lines against one network, interning emitter ids so that the hot
/// path allocates once per emitter, not once per hit.
///
/// The table follows the emitters alive rather than every one ever seen: an
/// id that only the table still holds (every hit, window, track and message of
/// its emitter is gone) is forgotten at the next sweep. A long-lived decoder
/// (the UDP socket's) would otherwise grow by every vessel that ever passed,
/// to the hard cap.
#[derive(Debug)]
pub struct Decoder {
    /// The interned ids, looked up by their text.
    emitters: FastSet<EmitterId>,
    /// The table's size at which the next new id first sweeps it.
    sweep_at: usize,
}

/// Interned emitter ids kept at most; past this the table is cleared (ids are
/// re-interned on their next hit, so nothing is lost but a few allocations).
/// Reached only when that many emitters are alive at once.
const MAX_INTERNED: usize = 100_000;

/// The table's size at its first sweep, and the least size a sweep sets for the
/// next one.
const FIRST_SWEEP_AT: usize = 1024;

impl Default for Decoder {
    fn default() -> Self {
        Self {
            emitters: FastSet::default(),
            sweep_at: FIRST_SWEEP_AT,
        }
    }
}

impl Decoder {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Emitter ids in the table now.
    #[must_use]
    pub fn interned_emitters(&self) -> usize {
        self.emitters.len()
    }

    /// Decodes one line (without its newline).
    pub fn decode_line(&mut self, line: &[u8], network: &Network) -> Result<Hit, WireError> {
        if line.len() > MAX_LINE_BYTES {
            return Err(WireError::TooLong {
                len: line.len(),
                max: MAX_LINE_BYTES,
            });
        }
        let text = std::str::from_utf8(line).map_err(|_| WireError::NotUtf8)?;
        let raw: WireHit<'_> = match scan::scan(text) {
            Some(raw) => raw,
            None => decode_with_serde(text)?,
        };
        let sensor = network
            .index_of(&raw.sensor)
            .ok_or_else(|| WireError::UnknownSensor(raw.sensor.clone().into_owned()))?;
        let emitter = self.intern(&raw.emitter)?;
        let rssi_dbm = match raw.rssi_dbm {
            Some(r) if r.is_finite() => Some(r as f32),
            Some(_) => return Err(WireError::BadRssi),
            None => None,
        };
        Ok(Hit {
            sensor,
            emitter,
            t_ns: raw.t_ns,
            seq: raw.seq,
            rssi_dbm,
        })
    }

    fn intern(&mut self, id: &str) -> Result<EmitterId, WireError> {
        if let Some(e) = self.emitters.get(id) {
            return Ok(e.clone());
        }
        if id.is_empty() || id.len() > MAX_EMITTER_ID_BYTES || id.chars().any(char::is_control) {
            return Err(WireError::BadEmitter);
        }
        if self.emitters.len() >= self.sweep_at {
            self.sweep();
        }
        if self.emitters.len() >= MAX_INTERNED {
            self.emitters.clear();
        }
        let e = EmitterId::new(id);
        self.emitters.insert(e.clone());
        Ok(e)
    }

    /// Forgets the ids that nothing but the table holds, and sets the next
    /// sweep at twice the ids left: one pass over the table per doubling keeps
    /// interning O(1) amortised. The table's capacity is cut to that size, so
    /// with a steady number of emitters alive its memory is steady too.
    fn sweep(&mut self) {
        self.emitters.retain(EmitterId::is_held_elsewhere);
        self.sweep_at = (2 * self.emitters.len()).max(FIRST_SWEEP_AT);
        self.emitters.shrink_to(self.sweep_at);
    }
}

/// Splits a buffer of NDJSON into lines, dropping a trailing `\r` and empty lines.
pub fn lines(buf: &[u8]) -> impl Iterator<Item = &[u8]> {
    buf.split(|b| *b == b'\n')
        .map(|l| l.strip_suffix(b"\r").unwrap_or(l))
        .filter(|l| !l.iter().all(u8::is_ascii_whitespace))
}

/// A line not in the plain shape [`scan`](scan::scan) reads, read by serde_json:
/// out of line, so that the common path's code stays small.
#[cold]
fn decode_with_serde(text: &str) -> Result<WireHit<'_>, WireError> {
    serde_json::from_str(text).map_err(|e| WireError::Malformed(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn network() -> Network {
        Config::embedded_default().expect("default config").network
    }

    fn line(sensor: &str, emitter: &str) -> Vec<u8> {
        format!(r#"{{"sensor":"{sensor}","emitter":"{emitter}","t_ns":1}}"#).into_bytes()
    }

    #[test]
    fn the_emitter_table_forgets_ids_nothing_else_holds_so_it_follows_the_live_emitters() {
        let net = network();
        let sensor = net.ids[0].clone();
        let mut d = Decoder::new();
        // Ten thousand emitters, each gone (its hit dropped) before the next.
        for i in 0..10_000 {
            let hit = d
                .decode_line(&line(&sensor, &format!("E-{i}")), &net)
                .expect("decodes");
            drop(hit);
            assert!(
                d.interned_emitters() <= FIRST_SWEEP_AT,
                "{i}: {}",
                d.interned_emitters()
            );
        }
        // Without the sweep the table would hold all ten thousand.
        assert!(d.emitters.capacity() < 4 * FIRST_SWEEP_AT);
    }

    #[test]
    fn an_id_still_held_survives_the_sweeps_and_is_shared_with_its_next_hits() {
        let net = network();
        let sensor = net.ids[0].clone();
        let mut d = Decoder::new();
        let kept = d
            .decode_line(&line(&sensor, "E-kept"), &net)
            .expect("decodes")
            .emitter;
        for i in 0..5_000 {
            let _ = d.decode_line(&line(&sensor, &format!("E-{i}")), &net);
        }
        let again = d
            .decode_line(&line(&sensor, "E-kept"), &net)
            .expect("decodes")
            .emitter;
        assert_eq!(again, kept);
        assert!(
            std::ptr::eq(again.as_str(), kept.as_str()),
            "one allocation"
        );
    }

    #[test]
    fn a_documented_hit_line_decodes() {
        let net = network();
        let id = net.ids[0].clone();
        let line = format!(
            r#"{{"sensor":"{id}","emitter":"E-244690000","t_ns":1696328102123456789,"seq":7,"rssi_dbm":-61.5}}"#
        );
        let hit = Decoder::new()
            .decode_line(line.as_bytes(), &net)
            .expect("decodes");
        assert_eq!(hit.t_ns, 1_696_328_102_123_456_789);
        assert_eq!(hit.emitter.as_str(), "E-244690000");
        assert_eq!(hit.seq, Some(7));
        assert_eq!(net.id(hit.sensor), id);
    }

    #[test]
    fn malformed_lines_are_rejected_with_a_reason() {
        let net = network();
        let id = net.ids[0].clone();
        let mut d = Decoder::new();
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (b"not json".to_vec(), "malformed"),
            (
                br#"{"sensor":"nope","emitter":"E","t_ns":1}"#.to_vec(),
                "unknown_sensor",
            ),
            (
                format!(r#"{{"sensor":"{id}","emitter":"E","t_ns":1.5}}"#).into_bytes(),
                "malformed",
            ),
            (
                format!(r#"{{"sensor":"{id}","emitter":"","t_ns":1}}"#).into_bytes(),
                "bad_emitter",
            ),
            (
                format!(r#"{{"sensor":"{id}","emitter":"E","t_ns":1,"x":2}}"#).into_bytes(),
                "malformed",
            ),
            (vec![0xff, 0xfe, b'{'], "not_utf8"),
            (vec![b' '; MAX_LINE_BYTES + 1], "too_long"),
        ];
        for (line, reason) in cases {
            let err = d.decode_line(&line, &net).expect_err("must be rejected");
            assert_eq!(err.reason(), reason, "{err}");
        }
    }

    #[test]
    fn lines_splits_crlf_and_skips_blank_lines() {
        let got: Vec<&[u8]> = lines(b"a\r\n\n  \nb\n").collect();
        assert_eq!(got, vec![b"a".as_slice(), b"b".as_slice()]);
    }
}
