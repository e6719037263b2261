//! Fuzzes everything a hit line meets before it is queued: the signed-line frame
//! parser, the authenticator (keys, tag, replay window) and the JSON hit decoder,
//! on arbitrary bytes. Any panic is a bug; rejections are the expected outcome.
//!
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run wire_decoder -- -max_total_time=300`

#![no_main]

use std::sync::OnceLock;

use beamfix::auth::{self, Authenticator, RawAuth, Verified};
use beamfix::config::Config;
use beamfix::wire::{self, Decoder};
use libfuzzer_sys::fuzz_target;

struct Fixture {
    config: Config,
    auth: Authenticator,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let config = Config::embedded_default().expect("embedded config");
        let mut raw = RawAuth {
            allow_unauthenticated: true,
            ..RawAuth::default()
        };
        for id in &config.network.ids {
            raw.keys.insert(id.clone(), "00".repeat(32));
        }
        let auth_config = auth::AuthConfig::validate(&raw, &config.network).expect("auth");
        let auth = Authenticator::new(auth_config, config.network.len());
        Fixture { config, auth }
    })
}

fuzz_target!(|data: &[u8]| {
    let f = fixture();
    let net = &f.config.network;
    let _ = auth::parse_frame(data);
    let mut decoder = Decoder::new();
    for line in wire::lines(data) {
        let payload = match f.auth.verify(line, net) {
            Ok(Verified::Signed { payload, .. }) | Ok(Verified::Unsigned(payload)) => payload,
            Err(_) => continue,
        };
        if let Ok(hit) = decoder.decode_line(payload, net) {
            // An accepted hit is valid by construction.
            assert!(hit.sensor.get() < net.len());
            assert!(!hit.emitter.as_str().is_empty());
            assert!(hit.rssi_dbm.is_none_or(f32::is_finite));
        }
    }
});
