//! The UDP source: each datagram holds one or more hit lines; decoded hits are
//! offered to the queue without waiting, and a full queue drops the hit with the
//! reason `queue_full` (waiting would only move the loss into the kernel buffer,
//! where it is not counted by reason).

use std::sync::Arc;

use tokio::net::UdpSocket;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

use super::{Gate, HitSender, LineDecoder, QueueError, Rejected, Transport};
use crate::admission::SourceLimiter;
use crate::metrics::{reason, Metrics};
use crate::wire;

/// Largest UDP payload, bytes: a datagram is never truncated.
const MAX_DATAGRAM_BYTES: usize = 65_535;

/// Binds the UDP socket with the configured receive buffer.
pub fn bind(addr: std::net::SocketAddr, recv_buffer_bytes: usize) -> std::io::Result<UdpSocket> {
    let domain = socket2::Domain::for_address(addr);
    let socket = socket2::Socket::new(domain, socket2::Type::DGRAM, Some(socket2::Protocol::UDP))?;
    if recv_buffer_bytes > 0 {
        // The kernel caps this at net.core.rmem_max; a smaller buffer still works.
        if let Err(e) = socket.set_recv_buffer_size(recv_buffer_bytes) {
            tracing::warn!(error = %e, recv_buffer_bytes, "cannot set the UDP receive buffer");
        }
    }
    socket.set_nonblocking(true)?;
    socket.bind(&addr.into())?;
    UdpSocket::from_std(socket.into())
}

/// Receives until `shutdown`.
pub async fn run(
    socket: UdpSocket,
    gate: Arc<Gate>,
    hits: HitSender,
    metrics: Metrics,
    shutdown: CancellationToken,
) {
    let limits = gate.config().limits.clone();
    let mut decoder = LineDecoder::new(&gate, Transport::Udp, &metrics);
    // Per source address, before any decoding: a flood from one address costs a
    // hash lookup per line, not an HMAC.
    let mut sources = SourceLimiter::new(
        limits.source_max_lines_per_s,
        limits.source_burst_lines,
        limits.max_sources,
    );
    let mut buf = vec![0_u8; MAX_DATAGRAM_BYTES];
    loop {
        let received = tokio::select! {
            biased;
            () = shutdown.cancelled() => break,
            r = socket.recv_from(&mut buf) => r,
        };
        let (n, peer) = match received {
            Ok(r) => r,
            Err(e) => {
                // A socket error concerns one datagram (for example an ICMP error
                // reported back); the socket stays usable.
                tracing::debug!(error = %e, "UDP receive error");
                continue;
            }
        };
        metrics.udp_datagrams.inc();
        let now = Instant::now();
        if n > limits.max_datagram_bytes {
            let e = Rejected::DatagramTooLong {
                len: n,
                max: limits.max_datagram_bytes,
            };
            decoder.reject_unread(&e, now);
            continue;
        }
        let now_ns = gate.now_ns(now);
        for line in wire::lines(&buf[..n]) {
            let evicted = sources.evicted();
            let admitted = sources.admit(&peer.ip(), now_ns);
            metrics.sources_evicted.inc_by(sources.evicted() - evicted);
            if !admitted {
                decoder.reject_unread(&Rejected::SourceRate, now);
                continue;
            }
            let Ok(hit) = decoder.decode(line, now) else {
                continue;
            };
            match hits.try_send(hit) {
                Ok(()) => {}
                Err(QueueError::Full) => decoder.reject(reason::QUEUE_FULL),
                Err(QueueError::Closed) => return,
            }
        }
    }
    tracing::debug!("UDP source stopped");
}
