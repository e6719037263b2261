//! The UDP source: each datagram holds one or more hit lines; decoded hits are
//! offered to the queue without waiting, and a full queue drops the hit with the
//! reason `queue_full` (waiting would only move the loss into the kernel buffer,
//! where it is not counted by reason).

use std::sync::Arc;

use tokio::net::UdpSocket;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

use super::{HitSender, LineDecoder, QueueError, Transport};
use crate::config::Config;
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
    config: Arc<Config>,
    hits: HitSender,
    metrics: Metrics,
    shutdown: CancellationToken,
) {
    let mut decoder = LineDecoder::new(config, Transport::Udp, &metrics);
    let mut buf = vec![0_u8; MAX_DATAGRAM_BYTES];
    loop {
        let received = tokio::select! {
            biased;
            () = shutdown.cancelled() => break,
            r = socket.recv_from(&mut buf) => r,
        };
        let n = match received {
            Ok((n, _peer)) => n,
            Err(e) => {
                // A socket error concerns one datagram (for example an ICMP error
                // reported back); the socket stays usable.
                tracing::debug!(error = %e, "UDP receive error");
                continue;
            }
        };
        metrics.udp_datagrams.inc();
        let now = Instant::now();
        for line in wire::lines(&buf[..n]) {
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
