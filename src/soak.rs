//! `beamfix bench soak`: the daemon as its own process (`beamfix serve` on
//! loopback) fed a live synthetic fleet over UDP at a fixed rate for a bounded
//! duration, with loss, hit-to-WebSocket latency and the daemon's resident memory
//! reported per interval (a markdown table, optionally CSV). It measures and
//! prints; it asserts nothing (docs/soak.md).
//!
//! The traffic is real time: a fleet of `rate / 2.4` vessels (each beam passes six
//! sensors in about 2.5 s) is simulated for `--cycle-s` seconds and replayed in a
//! loop, each round shifted to follow the last and under emitter ids of its own
//! (`E-B000001-r2`: a vessel replayed under its old id would jump back to where
//! it started, which the integrity monitor rightly takes for bad data), every hit
//! stamped with the instant it is due and sent alone in a datagram, as a sensor
//! reports it. Each round's vessels expire after `tracking.expire_after_s`, so
//! memory settles once that many seconds of rounds overlap. A fix's latency
//! is its arrival on the WebSocket minus the time stamp of the hit that completed
//! its window (`last_hit_t_ns`), which is when that hit was due to be sent: so
//! it includes any lateness of the sender. The sender also logs when it really
//! sent each hit ([`SendLog`]), and the table gives the latency from that
//! instant too, without the sender's lateness (the client's own scheduling
//! is still in it), and the daemon's own receive-to-publish p99 from its
//! histogram.

use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::app::wall_clock_ns;
use crate::auth::Signer;
use crate::config::{Method, EMBEDDED_DEFAULT};
use crate::loadtest::{
    fleet, kernel_udp_drops, probe_stream_message, quantile, StreamProbe, HITS_PER_VESSEL_S,
};

#[derive(Debug, Clone, clap::Args)]
pub struct SoakArgs {
    /// Hits per second offered over UDP (the fleet is sized for it).
    #[arg(long, default_value_t = 20_000)]
    pub rate: u64,
    /// Seconds of sending.
    #[arg(long, default_value_t = 600.0)]
    pub duration_s: f64,
    /// Seconds per reported interval.
    #[arg(long, default_value_t = 30.0)]
    pub interval_s: f64,
    /// Seconds of simulated traffic, replayed in a loop.
    #[arg(long, default_value_t = 60.0)]
    pub cycle_s: f64,
    /// Estimator of the daemon.
    #[arg(long, default_value = "wls")]
    pub method: Method,
    /// Record to this SQLite file while soaking (`[recording]` on).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Run the daemon with `server.realtime_priority` at this (0: off), and the
    /// bench's own sender and WebSocket client at the same priority, as they
    /// stand for machines of their own (sensors, a dashboard) that do not wait
    /// behind the daemon's threads.
    #[arg(long, default_value_t = 0)]
    pub realtime_priority: u8,
    /// Also write the per-interval table as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The daemon's addresses, from its `listening` log line.
struct Daemon {
    child: Child,
    udp: SocketAddr,
    http: SocketAddr,
    metrics: SocketAddr,
}

fn spawn_daemon(args: &SoakArgs, config_path: &std::path::Path) -> Result<Daemon> {
    let exe = std::env::current_exe().context("find the beamfix binary")?;
    let mut cmd = Command::new(exe);
    cmd.args(["--log-json", "serve", "--config"])
        .arg(config_path)
        .args(["--udp", "127.0.0.1:0", "--tcp", "127.0.0.1:0"])
        .args(["--http", "127.0.0.1:0", "--metrics", "127.0.0.1:0"])
        .env(
            "BEAMFIX_SOLVER__METHOD",
            format!("\"{}\"", args.method.as_str()),
        )
        .env("BEAMFIX_LOG", "warn,beamfix::app=info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if args.realtime_priority > 0 {
        cmd.env(
            "BEAMFIX_SERVER__REALTIME_PRIORITY",
            args.realtime_priority.to_string(),
        );
    }
    if let Some(path) = &args.recording {
        cmd.env("BEAMFIX_RECORDING__ENABLED", "true")
            .env("BEAMFIX_RECORDING__PATH", path);
    }
    let mut child = cmd.spawn().context("spawn beamfix serve")?;
    let stderr = child.stderr.take().context("daemon stderr")?;
    let mut lines = BufReader::new(stderr).lines();
    let addr = |v: &serde_json::Value, k: &str| -> Result<SocketAddr> {
        v["fields"][k]
            .as_str()
            .context("address in the listening line")?
            .parse()
            .context("address")
    };
    let (udp, http, metrics) = loop {
        let line = lines
            .next()
            .context("the daemon exited before listening")?
            .context("read the daemon's log")?;
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else {
            continue;
        };
        if v["fields"]["message"] == "listening" {
            break (addr(&v, "udp")?, addr(&v, "http")?, addr(&v, "metrics")?);
        }
    };
    std::thread::spawn(move || {
        for line in lines.map_while(std::result::Result::ok) {
            if line.contains("\"WARN\"") || line.contains("\"ERROR\"") {
                eprintln!("daemon: {line}");
            }
        }
    });
    Ok(Daemon {
        child,
        udp,
        http,
        metrics,
    })
}

/// The daemon's metrics exposition (a plain HTTP/1.0 GET).
fn scrape(addr: SocketAddr) -> Result<String> {
    let mut s = std::net::TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    s.write_all(b"GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n")?;
    let mut text = String::new();
    s.read_to_string(&mut text)?;
    Ok(text
        .split_once("\r\n\r\n")
        .map_or(text.clone(), |(_, b)| b.to_owned()))
}

/// `beamfix_heap_live_bytes` in MiB, NaN when the exposition has none (a
/// binary without the `heap-stats` feature).
fn heap_mib(text: &str) -> f64 {
    let name = "beamfix_heap_live_bytes";
    if text
        .lines()
        .any(|l| l.strip_prefix(name).is_some_and(|r| r.starts_with(' ')))
    {
        sum_of(text, name) / (1024.0 * 1024.0)
    } else {
        f64::NAN
    }
}

/// Sum of every series of `name` (whatever its labels) in an exposition.
fn sum_of(text: &str, name: &str) -> f64 {
    text.lines()
        .filter(|l| {
            l.strip_prefix(name)
                .is_some_and(|r| r.starts_with(' ') || r.starts_with('{'))
        })
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

/// What a histogram's cumulative buckets (`le`, count) say of its longest
/// observation, out of `total`: the bound of the first bucket holding them all.
fn longest_step(buckets: &[(String, f64)], total: f64) -> String {
    let bound = buckets
        .iter()
        .filter_map(|(le, n)| Some((le.parse::<f64>().ok()?, *n)))
        .find(|&(_, n)| n >= total)
        .map(|(le, _)| le);
    match bound {
        Some(le) if le.is_finite() => format!("every one within {:.2} ms", le * 1e3),
        _ => "some beyond the last bucket".to_owned(),
    }
}

/// A step histogram of an exposition summed up: count, mean, the bucket
/// holding the 99th percentile and the one holding every step; `None` when it
/// has no steps.
fn step_summary(text: &str, histogram: &str) -> Option<String> {
    let steps = sum_of(text, &format!("{histogram}_count"));
    if steps <= 0.0 {
        return None;
    }
    let buckets = sum_by_label(text, &format!("{histogram}_bucket"), "le");
    Some(format!(
        "{steps:.0}, mean {:.3} ms, p99 within {:.2} ms, {}",
        sum_of(text, &format!("{histogram}_sum")) / steps * 1e3,
        bucket_quantile(&[], &buckets, 0.99) * 1e3,
        longest_step(&buckets, steps)
    ))
}

/// The bound of the first bucket holding the share `q` of the observations a
/// histogram gained between two scrapes (cumulative `le` buckets, in order);
/// NaN when it gained none.
fn bucket_quantile(before: &[(String, f64)], now: &[(String, f64)], q: f64) -> f64 {
    let gained = |le: &str, n: f64| n - before.iter().find(|(b, _)| b == le).map_or(0.0, |b| b.1);
    let Some(total) = now.last().map(|(le, n)| gained(le, *n)) else {
        return f64::NAN;
    };
    if total <= 0.0 {
        return f64::NAN;
    }
    now.iter()
        .find(|(le, n)| gained(le, *n) >= q * total)
        .and_then(|(le, _)| le.parse().ok())
        .unwrap_or(f64::NAN)
}

/// Every series of `name` summed by the value of its label `label`, in the
/// exposition's order (series without the label are left out).
fn sum_by_label(text: &str, name: &str, label: &str) -> Vec<(String, f64)> {
    let key = format!("{label}=\"");
    let mut out: Vec<(String, f64)> = Vec::new();
    for l in text.lines() {
        let Some(rest) = l.strip_prefix(name).and_then(|r| r.strip_prefix('{')) else {
            continue;
        };
        let Some((labels, value)) = rest.rsplit_once("} ") else {
            continue;
        };
        // The label itself, not one whose name ends in it (`drop_reason`).
        let start = labels
            .strip_prefix(key.as_str())
            .map(|_| key.len())
            .or_else(|| labels.find(&format!(",{key}")).map(|i| i + 1 + key.len()));
        let (Some(v), Some(start)) = (value.trim().parse::<f64>().ok(), start) else {
            continue;
        };
        let tail = &labels[start..];
        let Some(end) = tail.find('"') else {
            continue;
        };
        let which = &tail[..end];
        match out.iter_mut().find(|(k, _)| k == which) {
            Some((_, sum)) => *sum += v,
            None => out.push((which.to_owned(), v)),
        }
    }
    out
}

/// One memory column over the run, MiB: after the first interval, the second
/// (the warm-up's end), the last, and the largest (NaN where no row has one).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Course {
    first: f64,
    second: f64,
    last: f64,
    max: f64,
}

impl Course {
    fn of<R>(rows: &[R], column: impl Fn(&R) -> f64) -> Self {
        let at = |row: Option<&R>| row.map_or(f64::NAN, &column);
        Self {
            first: at(rows.first()),
            second: at(rows.get(1)),
            last: at(rows.last()),
            // `f64::max` skips NaN: the largest of the values read.
            max: rows.iter().map(&column).fold(f64::NAN, f64::max),
        }
    }
}

/// Hits the [`SendLog`] remembers, the oldest forgotten first: 20 s of traffic
/// at 20,000 hits/s, far longer than any fix takes.
const SEND_LOG_HITS: usize = 400_000;

/// When the sender really sent each recent hit, against when it was due,
/// keyed by the hit's time stamp (its due instant), which the fix it completes
/// carries back as `last_hit_t_ns`. Bounded: the oldest entries go first.
#[derive(Debug, Default)]
struct SendLog {
    late_ns: HashMap<i64, i64>,
    order: VecDeque<i64>,
    /// Lateness of the hits sent since the last [`SendLog::take_interval`], ms.
    interval_ms: Vec<f64>,
}

impl SendLog {
    /// The hit stamped `due_ns` left the sender at `sent_ns` (both wall clock).
    /// Two hits with the same stamp share an entry: the later one's.
    fn sent(&mut self, due_ns: i64, sent_ns: i64) {
        if self.late_ns.insert(due_ns, sent_ns - due_ns).is_none() {
            self.order.push_back(due_ns);
            if self.order.len() > SEND_LOG_HITS {
                if let Some(old) = self.order.pop_front() {
                    self.late_ns.remove(&old);
                }
            }
        }
        self.interval_ms.push((sent_ns - due_ns) as f64 / 1e6);
    }

    /// How late the hit stamped `due_ns` was sent, if it is remembered.
    fn lateness_ns(&self, due_ns: i64) -> Option<i64> {
        self.late_ns.get(&due_ns).copied()
    }

    /// The lateness of the hits sent since the last call, ms, in the order
    /// sent (sorted by the caller, after letting go of the lock).
    fn take_interval(&mut self) -> Vec<f64> {
        std::mem::take(&mut self.interval_ms)
    }
}

/// A fix's arrival at the WebSocket client: its latency from the due instant
/// of the hit that completed its window, and from that hit's real send (None
/// when the send log no longer holds the hit).
#[derive(Debug, Clone, Copy)]
struct Arrival {
    from_due_ms: f64,
    from_send_ms: Option<f64>,
}

/// One reported interval.
#[derive(Debug, Clone)]
struct Row {
    t_s: f64,
    offered: u64,
    processed: u64,
    rejected: u64,
    kernel_drops: u64,
    recording_dropped: u64,
    fixes: usize,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    /// The p99 of the latency from the instant the hit was really sent.
    p99_from_send_ms: f64,
    /// The p99 of how late the sender sent its hits.
    send_late_p99_ms: f64,
    /// The daemon's own p99, from receiving the hit to publishing its fix: the
    /// bound of its histogram bucket (`beamfix_hit_to_publish_seconds`).
    daemon_p99_ms: f64,
    rss: crate::loadtest::Resident,
    /// `beamfix_heap_live_bytes` in MiB: what the daemon's allocator has handed
    /// out and not had back (NaN unless the binary has the `heap-stats`
    /// feature). RSS less this is what the allocator keeps, fragmentation
    /// included, plus stacks and mapped files.
    heap_mib: f64,
    /// The hypervisor's share of the machine's CPU time over the interval.
    steal_pct: f64,
}

impl Row {
    const HEADER: [&'static str; 18] = [
        "t_s",
        "offered",
        "processed",
        "rejected",
        "kernel_drops",
        "recording_dropped",
        "fixes_on_ws",
        "p50_ms",
        "p99_ms",
        "max_ms",
        "p99_from_send_ms",
        "send_late_p99_ms",
        "daemon_p99_le_ms",
        "rss_mib",
        "rss_anon_mib",
        "rss_file_mib",
        "heap_mib",
        "steal_pct",
    ];

    fn cells(&self) -> Vec<String> {
        vec![
            format!("{:.0}", self.t_s),
            self.offered.to_string(),
            self.processed.to_string(),
            self.rejected.to_string(),
            self.kernel_drops.to_string(),
            self.recording_dropped.to_string(),
            self.fixes.to_string(),
            format!("{:.2}", self.p50_ms),
            format!("{:.2}", self.p99_ms),
            format!("{:.1}", self.max_ms),
            format!("{:.2}", self.p99_from_send_ms),
            format!("{:.2}", self.send_late_p99_ms),
            format!("{:.2}", self.daemon_p99_ms),
            format!("{:.1}", self.rss.rss_mib()),
            format!("{:.1}", self.rss.anon_mib()),
            format!("{:.1}", self.rss.file_mib()),
            format!("{:.1}", self.heap_mib),
            format!("{:.1}", self.steal_pct),
        ]
    }
}

/// A config file for the soaked daemon: the embedded default with a random key
/// (from `seed`) for every sensor, and the signer that uses the same keys.
fn signed_config(net: &crate::config::Network, seed: u64) -> Result<(PathBuf, Signer)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut raw = crate::auth::RawAuth::default();
    let mut toml_text = format!("{EMBEDDED_DEFAULT}\n[auth.keys]\n");
    for id in &net.ids {
        let bytes: [u8; 32] = rng.random();
        let mut hex = Vec::new();
        crate::auth::encode_hex(&bytes, &mut hex);
        let hex = String::from_utf8(hex).context("hex key")?;
        toml_text.push_str(&format!("{id:?} = \"{hex}\"\n"));
        raw.keys.insert(id.to_string(), hex);
    }
    let auth = crate::auth::AuthConfig::validate(&raw, net)?;
    let path = std::env::temp_dir().join(format!("beamfix-soak-{}.toml", std::process::id()));
    // The file holds the keys: readable by this user only.
    let mut file = {
        use std::os::unix::fs::OpenOptionsExt;
        std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&path)
            .with_context(|| format!("create {}", path.display()))?
    };
    file.write_all(toml_text.as_bytes())
        .with_context(|| format!("write {}", path.display()))?;
    let first_seq = u64::try_from(wall_clock_ns() / 1000).unwrap_or(0);
    Ok((path, Signer::new(&auth, net, net, first_seq)))
}

/// `beamfix bench soak`.
pub fn soak(args: &SoakArgs) -> Result<()> {
    anyhow::ensure!(
        args.rate > 0 && args.duration_s > 0.0 && args.interval_s > 0.0 && args.cycle_s > 10.0,
        "rate, duration and interval must be positive and the cycle over 10 s"
    );
    let harness =
        crate::sched::Policy::checked(args.realtime_priority).context("--realtime-priority")?;
    let vessels = (args.rate as f64 / HITS_PER_VESSEL_S).ceil() as usize;
    eprintln!(
        "simulating {vessels} vessels for {} s of traffic",
        args.cycle_s
    );
    let scenario = fleet(vessels, args.cycle_s, args.seed)?;
    let hits = scenario.run().hits;
    let net = scenario.config.network.clone();
    let (Some(first), Some(last)) = (hits.first(), hits.last()) else {
        anyhow::bail!("the fleet made no hits");
    };
    // Each round follows the last by the data's span plus one mean gap.
    let round_ns = last.t_ns - first.t_ns + (1e9 / args.rate as f64) as i64;
    let first_ns = first.t_ns;
    let offered_hz = hits.len() as f64 / args.cycle_s;
    // The sensors sign their hits, as in service: a key per sensor, given to the
    // daemon in a config file of its own (the embedded default plus the keys).
    let (config_path, mut signer) = signed_config(&net, args.seed)?;
    let daemon = spawn_daemon(args, &config_path)?;
    let pid = daemon.child.id();
    let machine = crate::loadtest::machine();
    let udp_port = daemon.udp.port();
    let kernel_before = kernel_udp_drops(udp_port).unwrap_or(0);

    let sent = Arc::new(AtomicU64::new(0));
    let send_log: Arc<Mutex<SendLog>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let start_ns = wall_clock_ns() + 1_000_000_000;
    let end_ns = start_ns + (args.duration_s * 1e9) as i64;
    let sender = {
        let (sent, stop, target) = (sent.clone(), stop.clone(), daemon.udp);
        let send_log = send_log.clone();
        std::thread::spawn(move || -> Result<()> {
            crate::sched::enter_or_warn(harness, "bench sender");
            let socket = std::net::UdpSocket::bind("127.0.0.1:0")?;
            let mut line = Vec::with_capacity(128);
            let mut round = 0_i64;
            'rounds: loop {
                let shift = start_ns - first_ns + round * round_ns;
                for h in &hits {
                    let due = h.t_ns + shift;
                    if due >= end_ns || stop.load(Ordering::Relaxed) {
                        break 'rounds;
                    }
                    let now = wall_clock_ns();
                    if due > now + 200_000 {
                        std::thread::sleep(Duration::from_nanos((due - now) as u64));
                    }
                    let mut hit = h.clone();
                    hit.t_ns = due;
                    if round > 0 {
                        hit.emitter = crate::model::EmitterId::new(&format!(
                            "{}-r{round}",
                            h.emitter.as_str()
                        ));
                    }
                    line.clear();
                    signer.encode(&hit, &net, &mut line)?;
                    line.push(b'\n');
                    // Logged before it goes, so that its fix cannot arrive
                    // before the log holds it.
                    let sent_ns = wall_clock_ns();
                    send_log
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .sent(due, sent_ns);
                    socket.send_to(&line, target)?;
                    sent.fetch_add(1, Ordering::Relaxed);
                }
                round += 1;
            }
            Ok(())
        })
    };

    let rt = crate::sched::runtime(harness).context("start the async runtime")?;
    let latencies: Arc<Mutex<Vec<Arrival>>> = Arc::default();
    let client = {
        let latencies = latencies.clone();
        let send_log = send_log.clone();
        let url = format!("ws://{}/api/v1/stream", daemon.http);
        rt.spawn(async move {
            use futures_util::StreamExt;
            let ws_config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
                .read_buffer_size(16 * 1024);
            let Ok((mut ws, _)) =
                tokio_tungstenite::connect_async_with_config(url, Some(ws_config), true).await
            else {
                return 0_u64;
            };
            let mut missed = 0_u64;
            while let Some(Ok(msg)) = ws.next().await {
                let tokio_tungstenite::tungstenite::Message::Text(text) = msg else {
                    continue;
                };
                let at = wall_clock_ns();
                match probe_stream_message(text.as_str()) {
                    StreamProbe::Fix {
                        last_hit_t_ns: t, ..
                    } => {
                        let late_ns = send_log
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .lateness_ns(t);
                        let ms = (at - t) as f64 / 1e6;
                        let from_send_ms = late_ns.map(|l| (at - t - l) as f64 / 1e6);
                        latencies
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .push(Arrival {
                                from_due_ms: ms,
                                from_send_ms,
                            });
                    }
                    StreamProbe::Missed { count } => missed += count,
                    StreamProbe::Other => {}
                }
            }
            missed
        })
    };

    println!(
        "beamfix bench soak — {} — {machine}",
        crate::loadtest::today()
    );
    println!(
        "{vessels} vessels ({offered_hz:.0} hits/s offered, one hit per UDP datagram) for {} s, \
         method {}, recording {}, daemon threads {} (the bench's too); daemon pid {pid}",
        args.duration_s,
        args.method.as_str(),
        args.recording
            .as_ref()
            .map_or_else(|| "off".to_owned(), |p| p.display().to_string()),
        harness
    );
    println!();
    println!("| {} |", Row::HEADER.join(" | "));
    println!("|{}", "---|".repeat(Row::HEADER.len()));
    let mut csv = match &args.csv {
        Some(p) => {
            let mut f =
                std::fs::File::create(p).with_context(|| format!("create {}", p.display()))?;
            writeln!(f, "{}", Row::HEADER.join(","))?;
            Some(f)
        }
        None => None,
    };
    let mut rows: Vec<Row> = Vec::new();
    let mut all_latencies: Vec<f64> = Vec::new();
    let mut all_from_send: Vec<f64> = Vec::new();
    // Fixes whose hit the send log had forgotten (none expected).
    let mut unmatched = 0_usize;
    let mut all_send_late: Vec<f64> = Vec::new();
    let started = Instant::now();
    let interval = Duration::from_secs_f64(args.interval_s);
    let mut next = started + interval;
    let mut finished_at = None;
    let mut last_text = String::new();
    let mut publish_before: Vec<(String, f64)> = Vec::new();
    let run_cpu = crate::loadtest::CpuTimes::read();
    let mut interval_cpu = run_cpu;
    loop {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        next += interval;
        let sending = !sender.is_finished();
        if !sending && finished_at.is_none() {
            finished_at = Some(Instant::now());
        }
        let text = scrape(daemon.metrics).unwrap_or_default();
        let cpu = crate::loadtest::CpuTimes::read();
        let steal_pct = interval_cpu
            .zip(cpu)
            .map_or(f64::NAN, |(a, b)| b.since(a).steal_pct);
        interval_cpu = cpu;
        // Taken under the locks, sorted after: the sender and the client wait
        // on them.
        let arrivals =
            std::mem::take(&mut *latencies.lock().unwrap_or_else(PoisonError::into_inner));
        let mut send_late = send_log
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take_interval();
        unmatched += arrivals.iter().filter(|a| a.from_send_ms.is_none()).count();
        let mut lat: Vec<f64> = arrivals.iter().map(|a| a.from_due_ms).collect();
        let mut from_send: Vec<f64> = arrivals.iter().filter_map(|a| a.from_send_ms).collect();
        lat.sort_by(f64::total_cmp);
        from_send.sort_by(f64::total_cmp);
        send_late.sort_by(f64::total_cmp);
        let publish_now = sum_by_label(&text, "beamfix_hit_to_publish_seconds_bucket", "le");
        let row = Row {
            t_s: started.elapsed().as_secs_f64(),
            offered: sent.load(Ordering::Relaxed),
            processed: sum_of(&text, "beamfix_hits_processed_total") as u64,
            rejected: sum_of(&text, "beamfix_hits_rejected_total") as u64,
            kernel_drops: kernel_udp_drops(udp_port)
                .unwrap_or(0)
                .saturating_sub(kernel_before),
            recording_dropped: sum_of(&text, "beamfix_recording_dropped_total") as u64,
            fixes: lat.len(),
            p50_ms: quantile(&lat, 0.5),
            p99_ms: quantile(&lat, 0.99),
            max_ms: lat.last().copied().unwrap_or(f64::NAN),
            p99_from_send_ms: quantile(&from_send, 0.99),
            send_late_p99_ms: quantile(&send_late, 0.99),
            daemon_p99_ms: bucket_quantile(&publish_before, &publish_now, 0.99) * 1e3,
            rss: crate::loadtest::Resident::of(pid),
            heap_mib: heap_mib(&text),
            steal_pct,
        };
        println!("| {} |", row.cells().join(" | "));
        if let Some(f) = csv.as_mut() {
            writeln!(f, "{}", row.cells().join(","))?;
        }
        all_latencies.extend(lat);
        all_from_send.extend(from_send);
        all_send_late.extend(send_late);
        rows.push(row);
        if !text.is_empty() {
            last_text = text;
            publish_before = publish_now;
        }
        // One more interval after the sender stops, for the queues to drain.
        if finished_at.is_some_and(|t| t.elapsed() >= interval.min(Duration::from_secs(5))) {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    sender
        .join()
        .map_err(|_| anyhow::anyhow!("sender thread panicked"))??;
    // A graceful stop (SIGTERM), as an operator would.
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let mut child = daemon.child;
    let status = child.wait().context("wait for the daemon")?;
    let _ = std::fs::remove_file(&config_path);
    let missed = rt.block_on(client).unwrap_or(0);
    rt.shutdown_timeout(Duration::from_secs(1));

    let last = rows.last().context("no interval")?;
    all_latencies.sort_by(f64::total_cmp);
    all_from_send.sort_by(f64::total_cmp);
    all_send_late.sort_by(f64::total_cmp);
    println!();
    println!(
        "offered {} hits, processed {}, rejected {}, lost {} ({:.4} %: {} in the kernel's UDP buffer, \
         {} inside the daemon); recording dropped {}",
        last.offered,
        last.processed,
        last.rejected,
        last.offered.saturating_sub(last.processed),
        100.0 * last.offered.saturating_sub(last.processed) as f64 / last.offered.max(1) as f64,
        last.kernel_drops,
        last.offered
            .saturating_sub(last.processed)
            .saturating_sub(last.kernel_drops),
        last.recording_dropped
    );
    println!(
        "hit-to-WebSocket latency over {} fixes (ms): p50 {:.3}  p99 {:.3}  p99.9 {:.3}  max {:.1}; \
         the client missed {missed} messages",
        all_latencies.len(),
        quantile(&all_latencies, 0.5),
        quantile(&all_latencies, 0.99),
        quantile(&all_latencies, 0.999),
        all_latencies.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "the same from the instant each hit was really sent (ms): p50 {:.3}  p99 {:.3}  p99.9 {:.3}  max {:.1} \
         ({unmatched} fixes whose hit the send log no longer held left out); \
         the sender was late by p50 {:.3}  p99 {:.3}  max {:.1} ms",
        quantile(&all_from_send, 0.5),
        quantile(&all_from_send, 0.99),
        quantile(&all_from_send, 0.999),
        all_from_send.last().copied().unwrap_or(f64::NAN),
        quantile(&all_send_late, 0.5),
        quantile(&all_send_late, 0.99),
        all_send_late.last().copied().unwrap_or(f64::NAN)
    );
    let rss = Course::of(&rows, |r| r.rss.rss_mib());
    println!(
        "daemon RSS: {:.1} MiB after the first interval, {:.1} MiB at the second, {:.1} MiB at the end, \
         max {:.1} MiB; daemon exit {status}",
        rss.first, rss.second, rss.last, rss.max
    );
    let anon = Course::of(&rows, |r| r.rss.anon_mib());
    println!(
        "daemon anonymous RSS: {:.1} MiB at the second interval, {:.1} MiB at the end, max {:.1} MiB",
        anon.second, anon.last, anon.max
    );
    let heap = Course::of(&rows, |r| r.heap_mib);
    if !heap.max.is_nan() {
        println!(
            "daemon live heap (heap-stats): {:.1} MiB at the second interval, {:.1} MiB at the end, max {:.1} MiB",
            heap.second, heap.last, heap.max
        );
    }
    let rejected: Vec<String> = sum_by_label(&last_text, "beamfix_hits_rejected_total", "reason")
        .iter()
        .filter(|(_, n)| *n > 0.0)
        .map(|(r, n)| format!("{r} {n:.0}"))
        .collect();
    if !rejected.is_empty() {
        println!("rejected by reason: {}", rejected.join(", "));
    }
    for (what, histogram) in [
        ("expiry", "beamfix_expire_seconds"),
        ("snapshot", "beamfix_snapshot_step_seconds"),
    ] {
        if let Some(line) = step_summary(&last_text, histogram) {
            println!("engine {what} steps: {line} ({histogram}; no hit is handled during one)");
        }
    }
    println!("{}", crate::loadtest::host_line(run_cpu));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_memory_column_is_summed_up_by_its_first_second_last_and_largest_reading() {
        let mib = [100.0, 150.0, f64::NAN, 320.0, 310.0];
        assert_eq!(
            Course::of(&mib, |m| *m),
            Course {
                first: 100.0,
                second: 150.0,
                last: 310.0,
                max: 320.0
            }
        );
        // A column no row has (the heap without `heap-stats`) is NaN throughout.
        let none = Course::of(&[f64::NAN; 3], |m| *m);
        assert!(
            none.first.is_nan() && none.second.is_nan() && none.last.is_nan() && none.max.is_nan()
        );
        let one = Course::of(&[7.0], |m| *m);
        assert!(one.second.is_nan() && one.max == 7.0);
    }

    #[test]
    fn the_heap_column_reads_the_gauge_and_is_nan_without_it() {
        let with = "# TYPE beamfix_heap_live_bytes gauge\nbeamfix_heap_live_bytes 3145728\n";
        assert_eq!(heap_mib(with), 3.0);
        assert!(heap_mib("beamfix_hits_processed_total{transport=\"udp\"} 5\n").is_nan());
    }

    #[test]
    fn the_send_log_gives_a_hit_its_lateness_and_forgets_the_oldest_first() {
        let mut log = SendLog::default();
        log.sent(1_000, 1_250);
        log.sent(2_000, 1_900);
        assert_eq!(log.lateness_ns(1_000), Some(250));
        assert_eq!(log.lateness_ns(2_000), Some(-100));
        assert_eq!(log.lateness_ns(3_000), None);
        assert_eq!(log.take_interval(), vec![0.00025, -0.0001]);
        assert!(log.take_interval().is_empty());
        // A second hit with the same stamp takes the entry over.
        log.sent(2_000, 2_300);
        assert_eq!(log.lateness_ns(2_000), Some(300));
        assert_eq!(log.order.len(), 2);
        for i in 0..SEND_LOG_HITS {
            log.sent(10_000 + i as i64, 10_000 + i as i64);
        }
        assert_eq!(log.lateness_ns(1_000), None, "the oldest is forgotten");
        assert_eq!(log.lateness_ns(2_000), None);
        assert_eq!(log.lateness_ns(10_000), Some(0));
        assert_eq!(log.late_ns.len(), SEND_LOG_HITS);
    }

    /// Cumulative histogram buckets as `sum_by_label` reads them: two finite
    /// bounds (seconds) and `+Inf`.
    fn buckets(bounds: [&str; 2], counts: [f64; 3]) -> Vec<(String, f64)> {
        vec![
            (bounds[0].to_owned(), counts[0]),
            (bounds[1].to_owned(), counts[1]),
            ("+Inf".to_owned(), counts[2]),
        ]
    }

    #[test]
    fn a_step_histogram_is_summed_up_by_count_mean_p99_and_longest_bucket() {
        let text = "# HELP beamfix_expire_seconds x\n\
                    beamfix_expire_seconds_bucket{le=\"0.00001\"} 0\n\
                    beamfix_expire_seconds_bucket{le=\"0.00002\"} 99\n\
                    beamfix_expire_seconds_bucket{le=\"0.00004\"} 100\n\
                    beamfix_expire_seconds_bucket{le=\"+Inf\"} 100\n\
                    beamfix_expire_seconds_sum 0.0015\n\
                    beamfix_expire_seconds_count 100\n";
        assert_eq!(
            step_summary(text, "beamfix_expire_seconds").as_deref(),
            Some("100, mean 0.015 ms, p99 within 0.02 ms, every one within 0.04 ms")
        );
        assert_eq!(step_summary(text, "beamfix_snapshot_step_seconds"), None);
    }

    #[test]
    fn a_bucket_quantile_reads_what_the_histogram_gained_between_scrapes() {
        let buckets = |counts| buckets(["0.001", "0.002"], counts);
        // 100 before, all fast; then 100 more, 10 of them slow.
        let before = buckets([100.0, 100.0, 100.0]);
        let now = buckets([190.0, 200.0, 200.0]);
        assert_eq!(bucket_quantile(&before, &now, 0.5), 0.001);
        assert_eq!(bucket_quantile(&before, &now, 0.99), 0.002);
        assert_eq!(bucket_quantile(&[], &now, 0.99), 0.002);
        assert!(bucket_quantile(&now, &now, 0.99).is_nan());
        let slow = buckets([0.0, 0.0, 5.0]);
        assert_eq!(bucket_quantile(&[], &slow, 0.99), f64::INFINITY);
    }

    #[test]
    fn series_are_summed_by_the_value_of_one_label() {
        let text = "beamfix_hits_rejected_total{reason=\"stale\",transport=\"udp\"} 5\n\
                    beamfix_hits_rejected_total{reason=\"malformed\",transport=\"udp\"} 2\n\
                    beamfix_hits_rejected_total{reason=\"stale\",transport=\"tcp\"} 7\n\
                    beamfix_hits_rejected_total{transport=\"tcp\",reason=\"stale\"} 1\n\
                    beamfix_hits_rejected_total{drop_reason=\"x\"} 50\n\
                    beamfix_hits_rejected_total_other{reason=\"stale\"} 100\n\
                    beamfix_hits_rejected_total 9\n";
        assert_eq!(
            sum_by_label(text, "beamfix_hits_rejected_total", "reason"),
            vec![("stale".to_owned(), 13.0), ("malformed".to_owned(), 2.0)]
        );
    }

    #[test]
    fn the_longest_step_is_bounded_by_the_first_bucket_holding_every_one() {
        let buckets = |counts| buckets(["0.00001", "0.00002"], counts);
        assert_eq!(
            longest_step(&buckets([3.0, 4.0, 4.0]), 4.0),
            "every one within 0.02 ms"
        );
        assert_eq!(
            longest_step(&buckets([3.0, 3.0, 4.0]), 4.0),
            "some beyond the last bucket"
        );
    }

    #[test]
    fn series_are_summed_across_labels_but_not_across_names() {
        let text = "# HELP x\nbeamfix_hits_processed_total{transport=\"udp\"} 5\n\
                    beamfix_hits_processed_total{transport=\"tcp\"} 7\n\
                    beamfix_hits_processed_total_other 100\nbeamfix_fixes_total 3\n";
        assert_eq!(sum_of(text, "beamfix_hits_processed_total"), 12.0);
        assert_eq!(sum_of(text, "beamfix_fixes_total"), 3.0);
    }
}
