//! The simulator as a live sensor network: a scenario's hits, shifted so that the
//! scenario starts now, sent to a daemon over UDP and TCP in (scaled) real time.
//! Used by `beamfix simulate --send`, `beamfix demo` and the benchmarks.
//!
//! The schedule ([`due_offset`], [`shift_to`]) is pure; the senders are thin.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::Context;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

use crate::config::Network;
use crate::model::Hit;
use crate::records::HitRecord;

/// Largest datagram the UDP sender builds, bytes: one Ethernet MTU less IP and UDP
/// headers, as a sensor on a real network would send.
pub const MAX_DATAGRAM_BYTES: usize = 1472;
/// Hits sent together when they are due within this long of each other.
const BATCH_WINDOW: Duration = Duration::from_millis(2);
/// Reconnection back-off of the TCP sender, first and last.
const RECONNECT_FIRST: Duration = Duration::from_millis(100);
const RECONNECT_MAX: Duration = Duration::from_secs(2);

/// Where hits are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Udp(SocketAddr),
    Tcp(SocketAddr),
}

impl std::str::FromStr for Target {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parse = |rest: &str| {
            use std::net::ToSocketAddrs;
            rest.to_socket_addrs()
                .map_err(|e| format!("{rest}: {e}"))?
                .next()
                .ok_or_else(|| format!("{rest}: no address"))
        };
        if let Some(rest) = s.strip_prefix("udp://") {
            Ok(Self::Udp(parse(rest)?))
        } else if let Some(rest) = s.strip_prefix("tcp://") {
            Ok(Self::Tcp(parse(rest)?))
        } else {
            Err(format!(
                "{s:?}: expected udp://HOST:PORT or tcp://HOST:PORT"
            ))
        }
    }
}

/// Moves every hit by the same amount so that the first is at `start_ns`.
pub fn shift_to(hits: &mut [Hit], start_ns: i64) {
    let Some(first) = hits.first().map(|h| h.t_ns) else {
        return;
    };
    let shift = start_ns - first;
    for h in hits {
        h.t_ns += shift;
    }
}

/// Shifts hits for a replay starting at wall time `wall_start_ns` at `speed` times
/// real time, so that no hit is stamped later than the instant it is sent (a
/// daemon rejects hits from the future): at speed 1 the first hit is stamped
/// `wall_start_ns`; faster, the last hit is stamped the instant it goes out and
/// earlier ones lie in the past.
pub fn shift_for_replay(hits: &mut [Hit], wall_start_ns: i64, speed: f64) {
    let (Some(first), Some(last)) = (hits.first().map(|h| h.t_ns), hits.last().map(|h| h.t_ns))
    else {
        return;
    };
    let span_ns = (last - first) as f64;
    let lead_ns = (span_ns * (1.0 - 1.0 / speed.max(1.0))) as i64;
    shift_to(hits, wall_start_ns - lead_ns);
}

/// When a hit is due, counted from the first hit, at `speed` times real time.
#[must_use]
pub fn due_offset(first_t_ns: i64, t_ns: i64, speed: f64) -> Duration {
    let data_s = (t_ns - first_t_ns).max(0) as f64 / 1e9;
    Duration::from_secs_f64(data_s / speed.max(1e-9))
}

/// What one feed sent.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct FeedReport {
    pub udp_hits: u64,
    pub udp_datagrams: u64,
    pub tcp_hits: u64,
    /// TCP lines given up after a failed write (the connection is re-established).
    pub tcp_hits_lost: u64,
}

/// A TCP sender that reconnects.
#[derive(Debug)]
struct TcpSender {
    addr: SocketAddr,
    stream: Option<TcpStream>,
}

impl TcpSender {
    async fn connect(&mut self, shutdown: &CancellationToken) -> Option<&mut TcpStream> {
        let mut backoff = RECONNECT_FIRST;
        while self.stream.is_none() {
            match TcpStream::connect(self.addr).await {
                Ok(s) => {
                    let _ = s.set_nodelay(true);
                    self.stream = Some(s);
                }
                Err(e) => {
                    tracing::warn!(addr = %self.addr, error = %e, "TCP connect failed; retrying");
                    tokio::select! {
                        () = shutdown.cancelled() => return None,
                        () = tokio::time::sleep(backoff) => {}
                    }
                    backoff = (backoff * 2).min(RECONNECT_MAX);
                }
            }
        }
        self.stream.as_mut()
    }

    /// Writes `bytes`; on failure reconnects and tries once more. Returns whether
    /// the bytes were written.
    async fn send(&mut self, bytes: &[u8], shutdown: &CancellationToken) -> bool {
        for _ in 0..2 {
            let Some(stream) = self.connect(shutdown).await else {
                return false;
            };
            if stream.write_all(bytes).await.is_ok() {
                return true;
            }
            tracing::warn!(addr = %self.addr, "TCP write failed; reconnecting");
            self.stream = None;
        }
        false
    }
}

/// Sends `hits` (sorted by time) at `speed` times real time, each to the target
/// `route` picks for it, until done or `shutdown`.
pub async fn send(
    hits: &[Hit],
    net: &Network,
    route: impl Fn(&Hit) -> Target,
    speed: f64,
    shutdown: &CancellationToken,
) -> anyhow::Result<FeedReport> {
    send_signed(hits, net, None, route, speed, shutdown).await
}

/// As [`send`], each line signed by `signer` (for the sensors it has keys of).
pub async fn send_signed(
    hits: &[Hit],
    net: &Network,
    mut signer: Option<&mut crate::auth::Signer>,
    route: impl Fn(&Hit) -> Target,
    speed: f64,
    shutdown: &CancellationToken,
) -> anyhow::Result<FeedReport> {
    anyhow::ensure!(speed > 0.0 && speed.is_finite(), "speed must be positive");
    let mut report = FeedReport::default();
    let Some(first_t_ns) = hits.first().map(|h| h.t_ns) else {
        return Ok(report);
    };
    // Bound on first use, in the family of the first UDP target.
    let mut udp: Option<UdpSocket> = None;
    let mut tcp: Vec<TcpSender> = Vec::new();
    // Datagrams under construction, one per UDP target.
    let mut datagrams: Vec<(SocketAddr, Vec<u8>)> = Vec::new();
    let mut line = Vec::with_capacity(128);
    let start = Instant::now();
    let mut i = 0;
    while i < hits.len() {
        let due = due_offset(first_t_ns, hits[i].t_ns, speed);
        tokio::select! {
            () = shutdown.cancelled() => break,
            () = tokio::time::sleep_until(start + due) => {}
        }
        // Everything due within the batch window goes out now.
        let batch_end = due + BATCH_WINDOW;
        while i < hits.len() && due_offset(first_t_ns, hits[i].t_ns, speed) <= batch_end {
            let hit = &hits[i];
            i += 1;
            line.clear();
            match signer.as_deref_mut() {
                Some(s) => s.encode(hit, net, &mut line)?,
                None => serde_json::to_writer(&mut line, &HitRecord::new(hit, net))?,
            }
            line.push(b'\n');
            match route(hit) {
                Target::Udp(addr) => {
                    if udp.is_none() {
                        let local = if addr.is_ipv6() {
                            "[::]:0"
                        } else {
                            "0.0.0.0:0"
                        };
                        udp = Some(
                            UdpSocket::bind(local)
                                .await
                                .context("bind the UDP sender")?,
                        );
                    }
                    let Some(udp) = udp.as_ref() else { continue };
                    let slot = match datagrams.iter().position(|(a, _)| *a == addr) {
                        Some(k) => k,
                        None => {
                            datagrams.push((addr, Vec::with_capacity(MAX_DATAGRAM_BYTES)));
                            datagrams.len() - 1
                        }
                    };
                    let buf = &mut datagrams[slot].1;
                    if buf.len() + line.len() > MAX_DATAGRAM_BYTES {
                        udp.send_to(buf, addr).await?;
                        report.udp_datagrams += 1;
                        buf.clear();
                    }
                    buf.extend_from_slice(&line);
                    report.udp_hits += 1;
                }
                Target::Tcp(addr) => {
                    let k = match tcp.iter().position(|t| t.addr == addr) {
                        Some(k) => k,
                        None => {
                            tcp.push(TcpSender { addr, stream: None });
                            tcp.len() - 1
                        }
                    };
                    if tcp[k].send(&line, shutdown).await {
                        report.tcp_hits += 1;
                    } else {
                        report.tcp_hits_lost += 1;
                    }
                }
            }
        }
        for (addr, buf) in &mut datagrams {
            if let (false, Some(udp)) = (buf.is_empty(), udp.as_ref()) {
                udp.send_to(buf, *addr).await?;
                report.udp_datagrams += 1;
                buf.clear();
            }
        }
    }
    for t in &mut tcp {
        if let Some(s) = t.stream.as_mut() {
            let _ = s.flush().await;
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{EmitterId, SensorIndex};

    fn hit(t_ns: i64) -> Hit {
        Hit {
            sensor: SensorIndex(0),
            emitter: EmitterId::new("E"),
            t_ns,
            seq: None,
            rssi_dbm: None,
        }
    }

    #[test]
    fn shifting_keeps_the_spacing_and_moves_the_start() {
        let mut hits = vec![hit(100), hit(250), hit(1_000)];
        shift_to(&mut hits, 5_000);
        let t: Vec<i64> = hits.iter().map(|h| h.t_ns).collect();
        assert_eq!(t, vec![5_000, 5_150, 5_900]);
    }

    #[test]
    fn a_fast_replay_never_stamps_a_hit_after_it_is_sent() {
        let mut hits: Vec<Hit> = (0..=100).map(|k| hit(k * 1_000_000_000)).collect();
        let speed = 10.0;
        let wall_start = 1_000_000_000_000;
        shift_for_replay(&mut hits, wall_start, speed);
        let first = hits[0].t_ns;
        for h in &hits {
            let sent = wall_start + due_offset(first, h.t_ns, speed).as_nanos() as i64;
            assert!(h.t_ns <= sent + 1, "stamped {} sent {sent}", h.t_ns);
        }
        assert!((hits[100].t_ns - (wall_start + 10_000_000_000)).abs() <= 1);
        let mut live: Vec<Hit> = (0..3).map(hit).collect();
        shift_for_replay(&mut live, wall_start, 1.0);
        assert_eq!(live[0].t_ns, wall_start);
    }

    #[test]
    fn speed_scales_the_schedule() {
        assert_eq!(due_offset(0, 2_000_000_000, 1.0), Duration::from_secs(2));
        assert_eq!(
            due_offset(0, 2_000_000_000, 4.0),
            Duration::from_millis(500)
        );
        assert_eq!(due_offset(10, 5, 1.0), Duration::ZERO);
    }

    #[test]
    fn targets_parse_from_urls() {
        assert_eq!(
            "udp://127.0.0.1:4700".parse::<Target>(),
            Ok(Target::Udp(SocketAddr::from(([127, 0, 0, 1], 4700))))
        );
        assert!(matches!(
            "tcp://127.0.0.1:1".parse::<Target>(),
            Ok(Target::Tcp(_))
        ));
        assert!("http://x:1".parse::<Target>().is_err());
    }
}
