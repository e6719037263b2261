//! TLS on TCP ingest, on loopback with a self-signed certificate made for the
//! test: signed hits over TLS are accepted; a plain-text client is refused at the
//! handshake, counted, and gets nothing in.

use std::sync::Arc;

use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

use crate::helpers::{line, rhine, spawn_app_with, wait_until};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[allow(deprecated)] // rustls' ring provider, as the daemon uses (src/ingest/tls.rs)
async fn tcp_ingest_over_tls_accepts_signed_hits_and_refuses_plain_text() {
    let certified =
        rcgen::generate_simple_self_signed(vec!["localhost".to_owned()]).expect("certificate");
    let dir = std::env::temp_dir().join(format!("beamfix-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (cert_path, key_path) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_path, certified.cert.pem()).expect("write cert");
    std::fs::write(&key_path, certified.key_pair.serialize_pem()).expect("write key");
    let app =
        spawn_app_with(|c| c.auth.tcp_tls = Some((cert_path.clone(), key_path.clone()))).await;

    // A plain-text client: its bytes are not a TLS ClientHello.
    let traffic = rhine(30.0);
    let hits = &traffic.hits[..50];
    let mut plain = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    let bytes: Vec<u8> = hits.iter().flat_map(|h| line(h, &app.config)).collect();
    let _ = plain.write_all(&bytes).await;
    wait_until("the failed handshake to be counted", || async {
        app.metrics.tcp_tls_handshake_failures.get() == 1
    })
    .await;
    assert_eq!(app.processed(), 0);

    // A TLS client that trusts the certificate.
    let mut roots = rustls::RootCertStore::empty();
    roots.add(certified.cert.der().clone()).expect("root");
    let client = rustls::ClientConfig::builder_with_provider(Arc::new(
        rustls::crypto::ring::default_provider(),
    ))
    .with_safe_default_protocol_versions()
    .expect("versions")
    .with_root_certificates(roots)
    .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(Arc::new(client));
    let tcp = TcpStream::connect(app.addrs.tcp).await.expect("connect");
    let name = rustls::pki_types::ServerName::try_from("localhost").expect("name");
    let mut tls = connector.connect(name, tcp).await.expect("TLS handshake");
    let bytes: Vec<u8> = hits.iter().flat_map(|h| line(h, &app.config)).collect();
    tls.write_all(&bytes).await.expect("write");
    tls.flush().await.expect("flush");
    app.wait_processed(50).await;
    assert_eq!(
        app.metrics.hits_processed.with_label_values(&["tcp"]).get(),
        50
    );
    app.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}
