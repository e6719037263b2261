//! Optional TLS for TCP ingest (rustls, with the `ring` provider): the acceptor
//! built from `auth.tcp_tls_cert_path` and `auth.tcp_tls_key_path` (PEM). With
//! it, every TCP connection must complete a TLS handshake within
//! [`HANDSHAKE_TIMEOUT`] before any line is read; a failed one is counted and
//! closed. Signatures are still checked on every line: TLS keeps hits private
//! and the link's bytes intact, the HMAC says which sensor sent them.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::TlsAcceptor;

/// Longest a client may take to complete its TLS handshake.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// The TLS server config from a PEM certificate chain and private key.
///
/// The `ring` provider is used (rustls 0.23.48 deprecates it for lacking
/// post-quantum key exchange) because the default, aws-lc-rs, needs cmake to
/// build, which the CI machine does not have.
#[allow(deprecated)]
pub fn server_config(
    cert_path: &Path,
    key_path: &Path,
) -> anyhow::Result<Arc<rustls::ServerConfig>> {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert_path)
        .with_context(|| format!("read TLS certificate {}", cert_path.display()))?
        .collect::<Result<_, _>>()
        .with_context(|| format!("parse TLS certificate {}", cert_path.display()))?;
    anyhow::ensure!(
        !certs.is_empty(),
        "{}: no certificate in the file",
        cert_path.display()
    );
    let key = PrivateKeyDer::from_pem_file(key_path)
        .with_context(|| format!("read TLS private key {}", key_path.display()))?;
    let config = rustls::ServerConfig::builder_with_provider(Arc::new(
        rustls::crypto::ring::default_provider(),
    ))
    .with_safe_default_protocol_versions()
    .context("TLS protocol versions")?
    .with_no_client_auth()
    .with_single_cert(certs, key)
    .context("TLS certificate and key do not match")?;
    Ok(Arc::new(config))
}

/// The acceptor of a server config.
#[must_use]
pub fn acceptor(config: Arc<rustls::ServerConfig>) -> TlsAcceptor {
    TlsAcceptor::from(config)
}
