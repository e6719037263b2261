//! Property tests: the wire decoder and the signed-line frame parser never panic,
//! whatever the bytes, and a line signed with the right key always verifies
//! while any change to it never does.

use beamfix::auth::{self, AuthConfig, Authenticator, RawAuth, SensorKey, Verified};
use beamfix::config::{Config, Network};
use beamfix::wire::{self, Decoder};
use proptest::prelude::*;

const KEY_HEX: &str = "5ec7e75ec7e75ec7e75ec7e75ec7e75ec7e75ec7e75ec7e75ec7e75ec7e75ec7";

fn network() -> Network {
    static NETWORK: std::sync::LazyLock<Network> =
        std::sync::LazyLock::new(|| Config::embedded_default().expect("config").network);
    NETWORK.clone()
}

fn authenticator(net: &Network) -> Authenticator {
    let mut raw = RawAuth::default();
    for id in &net.ids {
        raw.keys.insert(id.clone(), KEY_HEX.into());
    }
    Authenticator::new(AuthConfig::validate(&raw, net).expect("auth"), net.len())
}

/// Bytes that look a little like hit lines, signed or not, to reach deeper
/// than uniformly random bytes would.
fn linelike() -> impl Strategy<Value = Vec<u8>> {
    let pieces = prop_oneof![
        Just(b"B1 ".to_vec()),
        Just(b"{\"sensor\":\"R1\",".to_vec()),
        Just(b"\"emitter\":\"E-1\",".to_vec()),
        Just(b"\"t_ns\":".to_vec()),
        Just(b"\"rssi_dbm\":".to_vec()),
        Just(b"\"seq\":".to_vec()),
        Just(b"}".to_vec()),
        Just(b" ".to_vec()),
        Just(b"0123456789abcdef0123456789abcdef".to_vec()),
        "[0-9]{1,25}".prop_map(String::into_bytes),
        "-?[0-9.eE+-]{1,12}".prop_map(String::into_bytes),
        proptest::collection::vec(any::<u8>(), 0..8),
    ];
    proptest::collection::vec(pieces, 0..16).prop_map(|v| v.concat())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn the_decoder_and_the_frame_parser_never_panic(
        bytes in prop_oneof![proptest::collection::vec(any::<u8>(), 0..1500), linelike()]
    ) {
        let net = network();
        let auth = authenticator(&net);
        let _ = auth::parse_frame(&bytes);
        let mut decoder = Decoder::new();
        for line in wire::lines(&bytes) {
            let _ = decoder.decode_line(line, &net);
            if let Ok(Verified::Signed { payload, .. }) = auth.verify(line, &net) {
                let _ = decoder.decode_line(payload, &net);
            }
        }
    }

    #[test]
    fn a_signed_line_verifies_once_and_any_changed_byte_is_refused(
        t_ns in any::<i64>(),
        seq in 0_u64..u64::MAX / 2,
        emitter in "[A-Za-z0-9-]{1,64}",
        flip_at in any::<prop::sample::Index>(),
        flip_to in any::<u8>(),
    ) {
        let net = network();
        let key = SensorKey::from_hex(KEY_HEX).expect("key");
        let payload = format!(r#"{{"sensor":"R2","emitter":"{emitter}","t_ns":{t_ns},"seq":{seq}}}"#);
        let mut line = Vec::new();
        key.sign_line("R2", seq, payload.as_bytes(), &mut line);
        let i = flip_at.index(line.len());
        let mut changed = line.clone();
        prop_assume!(changed[i] != flip_to);
        changed[i] = flip_to;
        // A fresh daemon, so the changed line is not refused as a replay.
        let fresh = authenticator(&net);
        prop_assert!(fresh.verify(&changed, &net).is_err(), "changed byte {i} accepted");
        let auth = authenticator(&net);
        let verified = auth.verify(&line, &net);
        let signed_ok = matches!(verified, Ok(Verified::Signed { seq: s, .. }) if s == seq);
        prop_assert!(signed_ok, "the signed line was refused: {:?}", verified);
        prop_assert!(auth.verify(&line, &net).is_err(), "a replay was accepted");
        let hit = match verified {
            Ok(Verified::Signed { payload, .. }) => Decoder::new().decode_line(payload, &net),
            other => panic!("{other:?}"),
        };
        prop_assert_eq!(hit.map(|h| h.t_ns), Ok(t_ns));
    }
}
