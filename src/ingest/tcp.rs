//! The TCP source: many sensors, each an NDJSON stream that may reconnect at any
//! time. A connection waits for room in the queue (backpressure reaches the
//! sensor through TCP), is closed when idle too long, and its bad lines are counted
//! without closing it. Connections beyond the limit are refused and counted.

use std::sync::Arc;

use tokio::io::{AsyncRead, AsyncReadExt};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio::time::Instant;
use tokio_rustls::TlsAcceptor;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use super::frame::LineFramer;
use super::{Gate, HitSender, LineDecoder, Rejected, Transport};
use crate::admission::TokenBucket;
use crate::metrics::Metrics;
use crate::wire::MAX_LINE_BYTES;

/// Bytes read from a connection at a time.
const READ_BYTES: usize = 16 * 1024;

/// Accepts until `shutdown`; connections run on `tasks`. With `tls`, each
/// connection must complete a TLS handshake first.
pub async fn run(
    listener: TcpListener,
    gate: Arc<Gate>,
    hits: HitSender,
    metrics: Metrics,
    shutdown: CancellationToken,
    tasks: TaskTracker,
    tls: Option<TlsAcceptor>,
) {
    let slots = Arc::new(Semaphore::new(gate.config().server.tcp_max_connections));
    loop {
        let accepted = tokio::select! {
            biased;
            () = shutdown.cancelled() => break,
            a = listener.accept() => a,
        };
        let (stream, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of file descriptors and the like: log, and keep accepting.
                tracing::warn!(error = %e, "TCP accept failed");
                continue;
            }
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            metrics.tcp_connections_rejected.inc();
            if let Some(suppressed) = connection_warning_now(&gate) {
                tracing::warn!(%peer, suppressed, "TCP connection refused: connection limit reached");
            }
            continue;
        };
        let (gate, hits, metrics, shutdown, tls) = (
            gate.clone(),
            hits.clone(),
            metrics.clone(),
            shutdown.clone(),
            tls.clone(),
        );
        tasks.spawn(async move {
            metrics.tcp_connections.inc();
            tracing::debug!(%peer, "TCP sensor connected");
            let end = match tls {
                None => connection(stream, gate, hits, &metrics, shutdown).await,
                Some(acceptor) => {
                    let handshake = tokio::select! {
                        () = shutdown.cancelled() => None,
                        r = tokio::time::timeout(
                            super::tls::HANDSHAKE_TIMEOUT,
                            acceptor.accept(stream),
                        ) => Some(r),
                    };
                    match handshake {
                        None => "shutdown",
                        Some(Ok(Ok(tls_stream))) => {
                            connection(tls_stream, gate, hits, &metrics, shutdown).await
                        }
                        Some(Ok(Err(e))) => {
                            metrics.tcp_tls_handshake_failures.inc();
                            if let Some(suppressed) = connection_warning_now(&gate) {
                                tracing::warn!(%peer, error = %e, suppressed, "TLS handshake failed");
                            }
                            "tls handshake failed"
                        }
                        Some(Err(_)) => {
                            metrics.tcp_tls_handshake_failures.inc();
                            if let Some(suppressed) = connection_warning_now(&gate) {
                                tracing::warn!(%peer, suppressed, "TLS handshake timed out");
                            }
                            "tls handshake timed out"
                        }
                    }
                }
            };
            metrics.tcp_connections.dec();
            tracing::debug!(%peer, end, "TCP sensor disconnected");
            drop(permit);
        });
    }
    tracing::debug!("TCP source stopped");
}

/// Whether a connection-level warning may be logged now (the gate's limiter at
/// the process clock): `Some(suppressed since the last one)`.
fn connection_warning_now(gate: &Gate) -> Option<u64> {
    gate.allow_connection_log(gate.now_ns(Instant::now()))
}

/// Serves one connection (plain or TLS); returns why it ended.
async fn connection<S: AsyncRead + Unpin>(
    mut stream: S,
    gate: Arc<Gate>,
    hits: HitSender,
    metrics: &Metrics,
    shutdown: CancellationToken,
) -> &'static str {
    let idle = gate.config().server.tcp_idle_timeout;
    let limits = &gate.config().limits;
    // The connection is the source: its lines are limited before any decoding.
    let mut source = TokenBucket::new(
        limits.source_max_lines_per_s,
        limits.source_burst_lines,
        gate.now_ns(Instant::now()),
    );
    let mut decoder = LineDecoder::new(&gate, Transport::Tcp, metrics);
    let mut framer = LineFramer::new(MAX_LINE_BYTES);
    let mut buf = vec![0_u8; READ_BYTES];
    loop {
        let read = tokio::select! {
            biased;
            () = shutdown.cancelled() => return "shutdown",
            r = tokio::time::timeout(idle, stream.read(&mut buf)) => r,
        };
        let n = match read {
            Err(_) => return "idle",
            Ok(Err(_)) => return "error",
            Ok(Ok(n)) => n,
        };
        let now = Instant::now();
        let now_ns = gate.now_ns(now);
        if n == 0 {
            if let Some(line) = framer.finish() {
                let decoded = match line {
                    Ok(_) if !source.try_take(now_ns) => {
                        decoder.reject_unread(&Rejected::SourceRate, now);
                        None
                    }
                    Ok(l) => decoder.decode(l, now).ok(),
                    Err(t) => {
                        decoder.too_long(t.len);
                        None
                    }
                };
                if let Some(hit) = decoded {
                    if hits.send(hit).await.is_err() {
                        return "pipeline closed";
                    }
                }
            }
            return "closed";
        }
        framer.extend(&buf[..n]);
        loop {
            let decoded = match framer.next_line() {
                None => break,
                Some(Ok(_)) if !source.try_take(now_ns) => {
                    decoder.reject_unread(&Rejected::SourceRate, now);
                    None
                }
                Some(Ok(line)) => decoder.decode(line, now).ok(),
                Some(Err(t)) => {
                    decoder.too_long(t.len);
                    None
                }
            };
            if let Some(hit) = decoded {
                if hits.send(hit).await.is_err() {
                    return "pipeline closed";
                }
            }
        }
    }
}
