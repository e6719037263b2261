//! Sensor message authentication (pure): the signed hit-line frame of
//! `docs/protocol.md`, its HMAC-SHA256 tag, and the per-sensor replay window.
//!
//! A signed line is
//!
//! ```text
//! B1 <tag: 32 hex digits> <sensor id> <seq> <hit line>
//! ```
//!
//! where the tag is HMAC-SHA256 (with the sensor's key) over `B1` and every byte
//! after the tag's trailing space, truncated to its first 128 bits. The sensor id
//! and sequence number are in the clear header, so the daemon finds the key and
//! checks the tag and the replay window before it parses any JSON: a forged or
//! replayed line costs one HMAC (two SHA-256 blocks for a typical line) and no
//! allocation.

use std::collections::BTreeMap;
use std::fmt;
use std::io::Write as _;
use std::sync::Mutex;

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::config::Network;
use crate::model::SensorIndex;

type HmacSha256 = Hmac<Sha256>;

/// The frame's version marker and first field.
pub const FRAME_VERSION: &[u8] = b"B1";
/// Bytes of the (truncated) tag.
pub const TAG_BYTES: usize = 16;
/// Hex digits of the tag on the wire.
pub const TAG_HEX_DIGITS: usize = 2 * TAG_BYTES;
/// Sequence numbers a sensor's messages may arrive out of order by and still be
/// accepted (once each).
pub const REPLAY_WINDOW: u64 = 4096;
/// Shortest and longest accepted key, bytes.
pub const MIN_KEY_BYTES: usize = 16;
pub const MAX_KEY_BYTES: usize = 64;

/// Why a line did not pass authentication. Each has a fixed label for counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// A plain hit line while signatures are required.
    #[error("line is not signed and unsigned lines are not accepted")]
    Unauthenticated,
    /// Starts like a signed line but its header does not parse.
    #[error("signed-line header is malformed")]
    BadFrame,
    /// The header names a sensor the network does not have.
    #[error("signed line names an unknown sensor")]
    UnknownSensor,
    /// The sensor has no key configured, so nothing it signs can be checked.
    #[error("sensor has no key configured")]
    NoKey,
    /// The tag does not match: wrong key, or altered bytes.
    #[error("tag does not match the line")]
    Forged,
    /// This sequence number was already accepted, or is older than the window.
    #[error("sequence number {seq} already seen or older than the replay window")]
    Replayed { seq: u64 },
    /// The hit inside names another sensor or sequence number than the header.
    #[error("the hit's sensor or seq differs from the signed header")]
    Mismatch,
}

impl AuthError {
    /// A short, fixed label for metrics.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Unauthenticated => "unauthenticated",
            Self::BadFrame => "bad_frame",
            Self::UnknownSensor => "unknown_sensor",
            Self::NoKey => "no_key",
            Self::Forged => "forged",
            Self::Replayed { .. } => "replayed",
            Self::Mismatch => "auth_mismatch",
        }
    }

    /// Every label [`AuthError::reason`] can return.
    pub const REASONS: [&'static str; 7] = [
        "unauthenticated",
        "bad_frame",
        "unknown_sensor",
        "no_key",
        "forged",
        "replayed",
        "auth_mismatch",
    ];
}

/// A signed line, split but not yet checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    pub tag: [u8; TAG_BYTES],
    pub sensor: &'a str,
    pub seq: u64,
    /// The bytes the tag covers (after `B1`): `<sensor> <seq> <hit line>`.
    pub signed: &'a [u8],
    /// The hit line.
    pub payload: &'a [u8],
}

/// Whether a line is in the signed format (it starts with `B1 `); a plain hit
/// line starts with `{`.
#[must_use]
pub fn is_framed(line: &[u8]) -> bool {
    line.len() > FRAME_VERSION.len()
        && line.starts_with(FRAME_VERSION)
        && line[FRAME_VERSION.len()] == b' '
}

fn hex_value(c: u8, upper_too: bool) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' if upper_too => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Decodes hex into `out`, which must be exactly half as long as `hex`. The tag
/// takes lower case only, so that a line has one encoding and any changed byte
/// is refused; keys in the config may be written in either case.
fn decode_hex(hex: &[u8], out: &mut [u8], upper_too: bool) -> Option<()> {
    if hex.len() != 2 * out.len() {
        return None;
    }
    for (o, pair) in out.iter_mut().zip(hex.chunks_exact(2)) {
        *o = (hex_value(pair[0], upper_too)? << 4) | hex_value(pair[1], upper_too)?;
    }
    Some(())
}

/// Writes `bytes` as lower-case hex.
pub fn encode_hex(bytes: &[u8], out: &mut Vec<u8>) {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    for b in bytes {
        out.push(DIGITS[usize::from(b >> 4)]);
        out.push(DIGITS[usize::from(b & 0xf)]);
    }
}

/// Splits a signed line into its fields; it never panics, whatever the bytes.
pub fn parse_frame(line: &[u8]) -> Result<Frame<'_>, AuthError> {
    if !is_framed(line) {
        return Err(AuthError::BadFrame);
    }
    let rest = &line[FRAME_VERSION.len() + 1..];
    if rest.len() < TAG_HEX_DIGITS + 1 || rest[TAG_HEX_DIGITS] != b' ' {
        return Err(AuthError::BadFrame);
    }
    let mut tag = [0_u8; TAG_BYTES];
    decode_hex(&rest[..TAG_HEX_DIGITS], &mut tag, false).ok_or(AuthError::BadFrame)?;
    let signed = &rest[TAG_HEX_DIGITS + 1..];
    let mut fields = signed.splitn(3, |b| *b == b' ');
    let sensor = fields.next().ok_or(AuthError::BadFrame)?;
    let seq = fields.next().ok_or(AuthError::BadFrame)?;
    let payload = fields.next().ok_or(AuthError::BadFrame)?;
    if sensor.is_empty() || seq.is_empty() || seq.len() > 20 || payload.is_empty() {
        return Err(AuthError::BadFrame);
    }
    let sensor = std::str::from_utf8(sensor).map_err(|_| AuthError::BadFrame)?;
    let seq = std::str::from_utf8(seq)
        .ok()
        .filter(|s| s.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|s| s.parse::<u64>().ok())
        .ok_or(AuthError::BadFrame)?;
    Ok(Frame {
        tag,
        sensor,
        seq,
        signed,
        payload,
    })
}

/// One sensor's key, ready to use (the HMAC's inner and outer pads are computed
/// once, so each message costs only its own blocks). Its `Debug` hides the key.
#[derive(Clone)]
pub struct SensorKey(HmacSha256);

impl fmt::Debug for SensorKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SensorKey(..)")
    }
}

/// Why a configured key was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("key is not hex")]
    NotHex,
    #[error("key is {got} bytes; {MIN_KEY_BYTES} to {MAX_KEY_BYTES} are accepted")]
    Length { got: usize },
}

impl SensorKey {
    /// A key from its bytes.
    pub fn from_bytes(key: &[u8]) -> Result<Self, KeyError> {
        if !(MIN_KEY_BYTES..=MAX_KEY_BYTES).contains(&key.len()) {
            return Err(KeyError::Length { got: key.len() });
        }
        HmacSha256::new_from_slice(key)
            .map(Self)
            .map_err(|_| KeyError::Length { got: key.len() })
    }

    /// A key from hex digits (as in the config file).
    pub fn from_hex(hex: &str) -> Result<Self, KeyError> {
        let hex = hex.trim().as_bytes();
        if !hex.len().is_multiple_of(2) {
            return Err(KeyError::NotHex);
        }
        let mut bytes = vec![0_u8; hex.len() / 2];
        decode_hex(hex, &mut bytes, true).ok_or(KeyError::NotHex)?;
        Self::from_bytes(&bytes)
    }

    fn mac(&self, signed: &[u8]) -> HmacSha256 {
        let mut mac = self.0.clone();
        mac.update(FRAME_VERSION);
        mac.update(signed);
        mac
    }

    /// Whether `tag` is the tag of `signed` (constant time).
    #[must_use]
    pub fn verify(&self, signed: &[u8], tag: &[u8; TAG_BYTES]) -> bool {
        self.mac(signed).verify_truncated_left(tag).is_ok()
    }

    /// Appends the signed line of `payload` (a hit line without newline) from
    /// sensor `sensor_id` with sequence number `seq` to `out`.
    pub fn sign_line(&self, sensor_id: &str, seq: u64, payload: &[u8], out: &mut Vec<u8>) {
        out.extend_from_slice(FRAME_VERSION);
        out.push(b' ');
        let tag_at = out.len();
        out.resize(tag_at + TAG_HEX_DIGITS + 1, b' ');
        let signed_at = out.len();
        out.extend_from_slice(sensor_id.as_bytes());
        out.push(b' ');
        // Writing to a Vec cannot fail.
        let _ = write!(out, "{seq} ");
        out.extend_from_slice(payload);
        let tag = self.mac(&out[signed_at..]).finalize().into_bytes();
        let mut hex = Vec::with_capacity(TAG_HEX_DIGITS);
        encode_hex(&tag[..TAG_BYTES], &mut hex);
        out[tag_at..tag_at + TAG_HEX_DIGITS].copy_from_slice(&hex);
    }
}

/// Which sequence numbers of one sensor have been accepted: the highest, and a
/// bitmap of the [`REPLAY_WINDOW`] below it (as IPsec's anti-replay window), so
/// datagrams reordered by the network are accepted once each.
#[derive(Debug, Clone)]
pub struct ReplayWindow {
    highest: Option<u64>,
    /// Bit `seq % REPLAY_WINDOW` is set when `seq` (within the window) was seen.
    seen: Box<[u64; (REPLAY_WINDOW / 64) as usize]>,
}

impl Default for ReplayWindow {
    fn default() -> Self {
        Self {
            highest: None,
            seen: Box::new([0; (REPLAY_WINDOW / 64) as usize]),
        }
    }
}

impl ReplayWindow {
    fn bit(seq: u64) -> (usize, u64) {
        let i = seq % REPLAY_WINDOW;
        ((i / 64) as usize, 1 << (i % 64))
    }

    /// Accepts `seq` if it is new (and records it), or says why not.
    pub fn accept(&mut self, seq: u64) -> Result<(), AuthError> {
        let Some(highest) = self.highest else {
            self.highest = Some(seq);
            let (w, b) = Self::bit(seq);
            self.seen[w] |= b;
            return Ok(());
        };
        if seq > highest {
            let advance = seq - highest;
            if advance >= REPLAY_WINDOW {
                self.seen.fill(0);
            } else {
                for s in highest + 1..=seq {
                    let (w, b) = Self::bit(s);
                    self.seen[w] &= !b;
                }
            }
            self.highest = Some(seq);
            let (w, b) = Self::bit(seq);
            self.seen[w] |= b;
            return Ok(());
        }
        if highest - seq >= REPLAY_WINDOW {
            return Err(AuthError::Replayed { seq });
        }
        let (w, b) = Self::bit(seq);
        if self.seen[w] & b != 0 {
            return Err(AuthError::Replayed { seq });
        }
        self.seen[w] |= b;
        Ok(())
    }

    /// The highest sequence number accepted.
    #[must_use]
    pub fn highest(&self) -> Option<u64> {
        self.highest
    }
}

/// `[auth]` as written.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawAuth {
    /// Accept plain (unsigned) hit lines: for the demo only.
    pub allow_unauthenticated: bool,
    /// Sensor id -> key, hex.
    pub keys: BTreeMap<String, String>,
    /// PEM certificate chain and private key: when both are set, TCP ingest
    /// takes TLS connections only.
    pub tcp_tls_cert_path: Option<std::path::PathBuf>,
    pub tcp_tls_key_path: Option<std::path::PathBuf>,
}

/// Why `[auth]` is invalid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthConfigError {
    #[error("auth.keys names {0:?}, which is not a sensor of the network")]
    UnknownSensor(String),
    #[error("auth.keys.{id}: {source}")]
    Key { id: String, source: KeyError },
    #[error("auth.tcp_tls_cert_path and auth.tcp_tls_key_path go together")]
    TlsPaths,
}

/// The sensor a key is given for: the one with exactly that id, or else the one
/// sensor whose id equals it ignoring ASCII case. Environment overrides arrive
/// lower-cased (`BEAMFIX_AUTH__KEYS__R1` sets `auth.keys.r1`), and a deployment
/// passes keys that way from its secret store; two sensors whose ids differ only
/// in case cannot be told apart so, and such a key names no sensor.
fn sensor_of_key_id(network: &Network, id: &str) -> Option<SensorIndex> {
    network.index_of(id).or_else(|| {
        let mut matching = network
            .ids
            .iter()
            .filter(|s| s.eq_ignore_ascii_case(id))
            .filter_map(|s| network.index_of(s));
        match (matching.next(), matching.next()) {
            (Some(only), None) => Some(only),
            _ => None,
        }
    })
}

/// Sensor keys by sensor index, and whether unsigned lines are accepted.
#[derive(Debug, Clone, Default)]
pub struct AuthConfig {
    pub allow_unauthenticated: bool,
    /// Indexed by [`SensorIndex`]; `None` for a sensor without a key.
    pub keys: Vec<Option<SensorKey>>,
    /// (certificate chain, private key) PEM files for TLS on TCP ingest.
    pub tcp_tls: Option<(std::path::PathBuf, std::path::PathBuf)>,
}

impl AuthConfig {
    /// Checks `[auth]` against the network: every key names a sensor and decodes.
    pub fn validate(raw: &RawAuth, network: &Network) -> Result<Self, AuthConfigError> {
        let mut keys = vec![None; network.len()];
        for (id, hex) in &raw.keys {
            let sensor = sensor_of_key_id(network, id)
                .ok_or_else(|| AuthConfigError::UnknownSensor(id.clone()))?;
            let key = SensorKey::from_hex(hex).map_err(|source| AuthConfigError::Key {
                id: id.clone(),
                source,
            })?;
            keys[sensor.get()] = Some(key);
        }
        let tcp_tls = match (&raw.tcp_tls_cert_path, &raw.tcp_tls_key_path) {
            (Some(cert), Some(key)) => Some((cert.clone(), key.clone())),
            (None, None) => None,
            _ => return Err(AuthConfigError::TlsPaths),
        };
        Ok(Self {
            allow_unauthenticated: raw.allow_unauthenticated,
            keys,
            tcp_tls,
        })
    }

    /// The key of a sensor, if it has one.
    #[must_use]
    pub fn key(&self, sensor: SensorIndex) -> Option<&SensorKey> {
        self.keys.get(sensor.get())?.as_ref()
    }

    /// Ids of the sensors without a key (their signed lines cannot be checked).
    #[must_use]
    pub fn sensors_without_key<'a>(&self, network: &'a Network) -> Vec<&'a str> {
        (0..network.len())
            .filter(|&i| self.keys.get(i).is_none_or(Option::is_none))
            .map(|i| network.ids[i].as_str())
            .collect()
    }
}

/// What passed authentication.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verified<'a> {
    /// A signed line whose tag and sequence number checked out.
    Signed {
        sensor: SensorIndex,
        seq: u64,
        payload: &'a [u8],
    },
    /// A plain line, accepted because unsigned lines are allowed.
    Unsigned(&'a [u8]),
}

/// The daemon's check of every line: keys, and one replay window per sensor,
/// shared by every transport (a line replayed over TCP after UDP is caught).
#[derive(Debug)]
pub struct Authenticator {
    config: AuthConfig,
    windows: Vec<Mutex<ReplayWindow>>,
}

impl Authenticator {
    #[must_use]
    pub fn new(config: AuthConfig, sensors: usize) -> Self {
        Self {
            config,
            windows: (0..sensors)
                .map(|_| Mutex::new(ReplayWindow::default()))
                .collect(),
        }
    }

    #[must_use]
    pub fn config(&self) -> &AuthConfig {
        &self.config
    }

    /// Checks one line (without newline): a signed line's header, tag and
    /// sequence number, in that order; the replay window only moves for a line
    /// whose tag is good, so forgeries cannot shift it.
    pub fn verify<'a>(&self, line: &'a [u8], network: &Network) -> Result<Verified<'a>, AuthError> {
        if !is_framed(line) {
            return if self.config.allow_unauthenticated {
                Ok(Verified::Unsigned(line))
            } else {
                Err(AuthError::Unauthenticated)
            };
        }
        let frame = parse_frame(line)?;
        let sensor = network
            .index_of(frame.sensor)
            .ok_or(AuthError::UnknownSensor)?;
        let key = self.config.key(sensor).ok_or(AuthError::NoKey)?;
        if !key.verify(frame.signed, &frame.tag) {
            return Err(AuthError::Forged);
        }
        let mut window = self.windows[sensor.get()]
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        window.accept(frame.seq)?;
        Ok(Verified::Signed {
            sensor,
            seq: frame.seq,
            payload: frame.payload,
        })
    }
}

/// The sensor side, for the simulator feed and the benchmarks: encodes hits as
/// lines, signed with their sensor's key when it has one (plain otherwise), each
/// sensor numbering its messages from `first_seq` up.
#[derive(Debug, Clone)]
pub struct Signer {
    /// By the feed's sensor index.
    keys: Vec<Option<SensorKey>>,
    next_seq: Vec<u64>,
}

impl Signer {
    /// Keys of `auth` (indexed by `auth_network`) for the sensors of
    /// `feed_network`, matched by id. A sensor that restarts must not reuse
    /// numbers: start from a clock reading, such as microseconds since the epoch.
    #[must_use]
    pub fn new(
        auth: &AuthConfig,
        auth_network: &Network,
        feed_network: &Network,
        first_seq: u64,
    ) -> Self {
        let keys: Vec<Option<SensorKey>> = feed_network
            .ids
            .iter()
            .map(|id| auth.key(auth_network.index_of(id)?).cloned())
            .collect();
        Self {
            next_seq: vec![first_seq; keys.len()],
            keys,
        }
    }

    /// Whether any sensor has a key.
    #[must_use]
    pub fn signs(&self) -> bool {
        self.keys.iter().any(Option::is_some)
    }

    /// Appends the line of `hit` (no newline) to `out`: signed, with the next
    /// sequence number of its sensor as its `seq`, when the sensor has a key.
    pub fn encode(
        &mut self,
        hit: &crate::model::Hit,
        network: &Network,
        out: &mut Vec<u8>,
    ) -> serde_json::Result<()> {
        let k = hit.sensor.get();
        let Some(Some(key)) = self.keys.get(k) else {
            return serde_json::to_writer(out, &crate::records::HitRecord::new(hit, network));
        };
        let seq = self.next_seq[k];
        self.next_seq[k] += 1;
        let mut record = crate::records::HitRecord::new(hit, network);
        record.seq = Some(seq);
        let payload = serde_json::to_vec(&record)?;
        key.sign_line(network.id(hit.sensor), seq, &payload, out);
        Ok(())
    }
}

/// Random keys for every sensor of `network` without one (for `beamfix demo`,
/// which signs its own feed), from `rng`.
pub fn fill_missing_keys(auth: &mut AuthConfig, network: &Network, rng: &mut impl rand::Rng) {
    auth.keys.resize(network.len(), None);
    for key in auth.keys.iter_mut().filter(|k| k.is_none()) {
        let bytes: [u8; 32] = rng.random();
        *key = SensorKey::from_bytes(&bytes).ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    const KEY_HEX: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

    fn network() -> Network {
        Config::embedded_default().expect("config").network
    }

    fn authenticator(allow_unauthenticated: bool) -> (Authenticator, Network) {
        let net = network();
        let mut raw = RawAuth {
            allow_unauthenticated,
            ..RawAuth::default()
        };
        raw.keys.insert(net.ids[0].clone(), KEY_HEX.into());
        let config = AuthConfig::validate(&raw, &net).expect("valid");
        (Authenticator::new(config, net.len()), net)
    }

    fn signed(key: &SensorKey, sensor: &str, seq: u64, payload: &str) -> Vec<u8> {
        let mut out = Vec::new();
        key.sign_line(sensor, seq, payload.as_bytes(), &mut out);
        out
    }

    #[test]
    fn a_signed_line_verifies_and_yields_its_payload() {
        let (auth, net) = authenticator(false);
        let key = SensorKey::from_hex(KEY_HEX).expect("key");
        let id = net.ids[0].clone();
        let payload = format!(r#"{{"sensor":"{id}","emitter":"E-1","t_ns":5}}"#);
        let line = signed(&key, &id, 42, &payload);
        assert!(line.starts_with(b"B1 "));
        match auth.verify(&line, &net) {
            Ok(Verified::Signed {
                sensor,
                seq,
                payload: p,
            }) => {
                assert_eq!(sensor, SensorIndex(0));
                assert_eq!(seq, 42);
                assert_eq!(p, payload.as_bytes());
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn forged_replayed_and_unsigned_lines_are_rejected_with_their_reasons() {
        let (auth, net) = authenticator(false);
        let key = SensorKey::from_hex(KEY_HEX).expect("key");
        let other = SensorKey::from_bytes(&[7; 32]).expect("key");
        let id = net.ids[0].clone();
        let payload = format!(r#"{{"sensor":"{id}","emitter":"E-1","t_ns":5}}"#);
        let good = signed(&key, &id, 1, &payload);
        assert!(auth.verify(&good, &net).is_ok());
        let reason = |line: &[u8]| auth.verify(line, &net).map(|_| ()).map_err(|e| e.reason());
        assert_eq!(reason(&good), Err("replayed"));
        assert_eq!(reason(&signed(&other, &id, 2, &payload)), Err("forged"));
        let mut altered = signed(&key, &id, 3, &payload);
        let n = altered.len();
        altered[n - 3] = b'6';
        assert_eq!(reason(&altered), Err("forged"));
        assert_eq!(reason(payload.as_bytes()), Err("unauthenticated"));
        assert_eq!(reason(b"B1 zz"), Err("bad_frame"));
        let unknown = signed(&key, "R99", 4, &payload);
        assert_eq!(reason(&unknown), Err("unknown_sensor"));
        let no_key = signed(&key, &net.ids[1], 4, &payload);
        assert_eq!(reason(&no_key), Err("no_key"));
        // Forgeries did not move the window: seq 3 (forged above) is still new.
        assert!(auth.verify(&signed(&key, &id, 3, &payload), &net).is_ok());
    }

    #[test]
    fn unsigned_lines_pass_only_when_allowed() {
        let (auth, net) = authenticator(true);
        assert_eq!(auth.verify(b"{}", &net), Ok(Verified::Unsigned(b"{}")));
    }

    #[test]
    fn the_replay_window_accepts_reordered_numbers_once_and_refuses_old_ones() {
        let mut w = ReplayWindow::default();
        for seq in [10, 12, 11, 15, 13] {
            assert_eq!(w.accept(seq), Ok(()), "{seq}");
        }
        for seq in [10, 11, 12, 13, 15] {
            assert_eq!(w.accept(seq), Err(AuthError::Replayed { seq }));
        }
        assert_eq!(w.accept(14), Ok(()));
        assert_eq!(w.accept(15 + REPLAY_WINDOW), Ok(()));
        assert_eq!(w.accept(15), Err(AuthError::Replayed { seq: 15 }));
        assert_eq!(w.accept(16), Ok(()), "just inside the window, unseen");
        assert_eq!(w.accept(15 + 2 * REPLAY_WINDOW + 7), Ok(()));
        assert_eq!(
            w.accept(16 + REPLAY_WINDOW),
            Err(AuthError::Replayed {
                seq: 16 + REPLAY_WINDOW
            }),
            "now behind the window"
        );
        assert_eq!(w.highest(), Some(15 + 2 * REPLAY_WINDOW + 7));
    }

    #[test]
    fn a_signer_numbers_each_sensor_and_its_lines_verify_once() {
        let (auth, net) = authenticator(false);
        let mut signer = Signer::new(auth.config(), &net, &net, 100);
        assert!(signer.signs());
        let hit = |sensor: u16, t_ns: i64| crate::model::Hit {
            sensor: SensorIndex(sensor),
            emitter: crate::model::EmitterId::new("E-1"),
            t_ns,
            seq: None,
            rssi_dbm: None,
        };
        let mut lines = Vec::new();
        for t in 0..3 {
            let mut out = Vec::new();
            signer.encode(&hit(0, t), &net, &mut out).expect("encode");
            lines.push(out);
        }
        let mut plain = Vec::new();
        signer.encode(&hit(1, 0), &net, &mut plain).expect("encode");
        assert!(plain.starts_with(b"{"), "sensor without key: plain line");
        for (i, line) in lines.iter().enumerate() {
            match auth.verify(line, &net) {
                Ok(Verified::Signed { seq, .. }) => assert_eq!(seq, 100 + i as u64),
                other => panic!("{other:?}"),
            }
            assert!(auth.verify(line, &net).is_err(), "second time is a replay");
        }
    }

    #[test]
    fn keys_must_be_hex_of_a_sane_length() {
        assert_eq!(SensorKey::from_hex("xyz0").err(), Some(KeyError::NotHex));
        assert_eq!(
            SensorKey::from_hex("0011").err(),
            Some(KeyError::Length { got: 2 })
        );
        assert!(SensorKey::from_hex(KEY_HEX).is_ok());
        let net = network();
        let mut raw = RawAuth::default();
        raw.keys.insert("R99".into(), KEY_HEX.into());
        assert!(matches!(
            AuthConfig::validate(&raw, &net),
            Err(AuthConfigError::UnknownSensor(_))
        ));
    }

    #[test]
    fn the_tag_matches_an_independent_hmac_computation() {
        // HMAC-SHA256 of "B1" + "R1 7 {}" with the RFC 4231 test-case-2 style
        // key, computed with the hmac crate directly, truncated to 16 bytes.
        let key = SensorKey::from_bytes(b"0123456789abcdef").expect("key");
        let line = signed(&key, "R1", 7, "{}");
        let mut mac = HmacSha256::new_from_slice(b"0123456789abcdef").expect("mac");
        mac.update(b"B1R1 7 {}");
        let full = mac.finalize().into_bytes();
        let mut hex = Vec::new();
        encode_hex(&full[..TAG_BYTES], &mut hex);
        assert_eq!(&line[3..3 + TAG_HEX_DIGITS], hex.as_slice());
        assert_eq!(&line[3 + TAG_HEX_DIGITS..], b" R1 7 {}");
    }
}
