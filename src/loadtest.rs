//! The loopback benchmarks behind `beamfix bench ingest|latency|memory`: a
//! synthetic fleet on the Rhine network, simulated, pre-encoded into datagrams,
//! and sent by a paced sender thread to a daemon running in the same process on
//! 127.0.0.1 (every port 0). They measure and print; nothing here asserts a time.
//!
//! - `ingest`: hits/s offered over UDP; hits received, processed and dropped
//!   inside the daemon (by reason) and in the kernel (the socket's drop counter).
//! - `latency`: from the send of the datagram holding the hit that completed a
//!   window to the arrival of its fix on a WebSocket client (p50 .. max).
//! - `memory`: resident memory growth per tracked vessel, by driving the daemon's
//!   engine directly with two fleet sizes and taking the slope.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::app::{wall_clock_ns, App};
use crate::config::{Config, Method, EMBEDDED_DEFAULT};
use crate::model::Hit;
use crate::records::HitRecord;
use crate::sim::{RawSimulation, RawVessel, Scenario};

#[derive(Debug, Clone, clap::Args)]
pub struct FleetArgs {
    /// Vessels in the synthetic fleet.
    #[arg(long, default_value_t = 2000)]
    pub vessels: usize,
    /// Estimator (`wls`, the default of the service, or `paper`).
    #[arg(long, default_value = "wls")]
    pub method: Method,
    /// Seed of the fleet and its simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Engine tasks (`server.engine_shards`; 0, the default, is one per core).
    #[arg(long, default_value_t = 0)]
    pub shards: usize,
    /// Send plain hit lines (auth.allow_unauthenticated) instead of lines signed
    /// with per-sensor keys, to measure what authentication costs.
    #[arg(long)]
    pub unsigned: bool,
    /// `server.shed_from_queue_share` (default: the config's, 0.5); 1 solves
    /// every window however far the engines fall behind.
    #[arg(long)]
    pub shed_from_queue_share: Option<f64>,
    /// `server.shed_max_one_in` (default: the config's, 4): the fewest windows
    /// an engine far behind solves, one in this many.
    #[arg(long)]
    pub shed_max_one_in: Option<u32>,
}

impl FleetArgs {
    /// `--shards` resolved as `server.engine_shards` is.
    #[must_use]
    pub fn engine_shards(&self) -> usize {
        crate::config::resolve_engine_shards(self.shards)
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct IngestArgs {
    /// Hits per second offered over UDP.
    #[arg(long, default_value_t = 200_000)]
    pub rate: u64,
    /// Largest datagram, bytes: 1472 (one Ethernet MTU) packs about 22 hits.
    #[arg(long, default_value_t = crate::feed::MAX_DATAGRAM_BYTES)]
    pub datagram_bytes: usize,
    /// Seconds of sending.
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    #[command(flatten)]
    pub fleet: FleetArgs,
}

#[derive(Debug, Clone, clap::Args)]
pub struct LatencyArgs {
    /// Hits per second offered over UDP.
    #[arg(long, default_value_t = 20_000)]
    pub rate: u64,
    /// Largest datagram, bytes. The default, 1, sends each hit alone, as a sensor
    /// reports a hit the moment it sees it.
    #[arg(long, default_value_t = 1)]
    pub datagram_bytes: usize,
    /// Seconds of sending.
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    /// Also write every fix's send and arrival here, as CSV (`sent_ms,arrived_ms,
    /// latency_ms`; times in ms after the client connected), to see when the slow
    /// ones came.
    #[arg(long)]
    pub arrivals: Option<std::path::PathBuf>,
    /// Run the daemon with `server.realtime_priority` at this (0: off), and the
    /// bench's sender and client threads at the same priority (they share its
    /// runtime).
    #[arg(long, default_value_t = 0)]
    pub realtime_priority: u8,
    #[command(flatten)]
    pub fleet: FleetArgs,
}

#[derive(Debug, Clone, clap::Args)]
pub struct MemoryArgs {
    /// The larger fleet; the smaller is a quarter of it.
    #[arg(long, default_value_t = 4000)]
    pub vessels: usize,
    /// Seconds of simulated traffic per vessel: a fix per hit, about 2.4 a second,
    /// so 150 s fills the default 256-point track history.
    #[arg(long, default_value_t = 150.0)]
    pub duration_s: f64,
    /// Estimator; the state kept per vessel is the same for both, `paper` is faster.
    #[arg(long, default_value = "paper")]
    pub method: Method,
}

/// Beam hits per vessel per second of the synthetic fleet, about: six sensors,
/// rotation periods around 2.5 s.
pub(crate) const HITS_PER_VESSEL_S: f64 = 2.4;

/// A synthetic fleet on the Rhine network: under way on rectangular loops in the
/// reach, or (one in five) at anchor, periods 2 to 3 s.
pub fn fleet(vessels: usize, duration_s: f64, seed: u64) -> Result<Scenario> {
    // The daemon under test takes `BEAMFIX_SECTION__KEY` overrides, as `serve` does.
    let config = Config::from_toml_with_env(EMBEDDED_DEFAULT, std::env::vars())?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let raw: Vec<RawVessel> = (0..vessels)
        .map(|i| {
            let lat0 = rng.random_range(49.2130..49.2220);
            let lon0 = rng.random_range(8.3825..8.3850);
            let dlat = rng.random_range(0.0030..0.0050);
            let dlon = rng.random_range(0.0020..0.0030);
            let anchored = i % 5 == 4;
            RawVessel {
                emitter: format!("E-B{i:06}"),
                name: String::new(),
                period_s: rng.random_range(2.0..3.0),
                period_jitter_s: 0.0,
                waypoints: if anchored {
                    vec![[lat0, lon0]]
                } else {
                    vec![
                        [lat0, lon0],
                        [lat0 + dlat, lon0],
                        [lat0 + dlat, lon0 + dlon],
                        [lat0, lon0 + dlon],
                    ]
                },
                speed_mps: rng.random_range(1.0..4.0),
                turn_rate_deg_s: 6.0,
                looped: true,
                start_offset_s: rng.random_range(0.0..300.0),
                heading_deg: rng.random_range(0.0..360.0),
            }
        })
        .collect();
    let simulation = RawSimulation {
        start_ns: 1_700_000_000_000_000_000,
        duration_s,
        seed,
        timing_sigma_s: None,
        propagation_delay: true,
        missed_detection_prob: 0.02,
        spurious_rate_hz: 0.0,
        clock_offsets_s: HashMap::new(),
    };
    Scenario::build(config, simulation, &raw).context("synthetic fleet")
}

/// One pre-encoded datagram and when it is due, from the start of sending.
#[derive(Debug, Clone)]
pub struct Datagram {
    pub due: Duration,
    pub bytes: Vec<u8>,
    /// Hits inside.
    pub hits: u32,
}

/// Packs time-sorted hits into datagrams of at most `max_bytes`, each due when
/// its first hit is (at `speed` times real time).
/// Lines are signed with the sensors' keys in `config.auth`, where they have one.
pub fn pack(hits: &[Hit], config: &Config, speed: f64, max_bytes: usize) -> Result<Vec<Datagram>> {
    let first = hits.first().map_or(0, |h| h.t_ns);
    let mut out: Vec<Datagram> = Vec::new();
    let mut line = Vec::with_capacity(192);
    let mut signer = crate::auth::Signer::new(
        &config.auth,
        &config.network,
        &config.network,
        u64::try_from(wall_clock_ns() / 1000).unwrap_or(0),
    );
    for h in hits {
        line.clear();
        signer.encode(h, &config.network, &mut line)?;
        line.push(b'\n');
        let due = crate::feed::due_offset(first, h.t_ns, speed);
        match out.last_mut() {
            Some(d) if d.bytes.len() + line.len() <= max_bytes => {
                d.bytes.extend_from_slice(&line);
                d.hits += 1;
            }
            _ => out.push(Datagram {
                due,
                bytes: line.clone(),
                hits: 1,
            }),
        }
    }
    Ok(out)
}

/// The value at quantile `q` (0..=1) of sorted values (nearest rank).
#[must_use]
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// "p50 ..  p90 ..  p99 ..  p99.9 ..  max .." of sorted values, with `decimals`
/// decimals.
#[must_use]
pub fn percentiles(sorted: &[f64], decimals: usize) -> String {
    let max = sorted.last().copied().unwrap_or(f64::NAN);
    format!(
        "p50 {:.d$}  p90 {:.d$}  p99 {:.d$}  p99.9 {:.d$}  max {max:.d$}",
        quantile(sorted, 0.5),
        quantile(sorted, 0.9),
        quantile(sorted, 0.99),
        quantile(sorted, 0.999),
        d = decimals
    )
}

/// The upper bound of the histogram bucket holding quantile `q`: an upper bound
/// of that quantile, at the bucket resolution (a factor of 2 here).
#[must_use]
pub fn histogram_quantile(h: &prometheus::Histogram, q: f64) -> f64 {
    use prometheus::core::Collector;
    let families = h.collect();
    let Some(metric) = families.first().and_then(|f| f.get_metric().first()) else {
        return f64::NAN;
    };
    let hist = metric.get_histogram();
    let wanted = q * hist.get_sample_count() as f64;
    hist.get_bucket()
        .iter()
        .find(|b| b.cumulative_count() as f64 >= wanted)
        .map_or(f64::INFINITY, |b| b.upper_bound())
}

/// Drops counted by the kernel on the UDP socket bound to `port` (the last column
/// of `/proc/net/udp`), if it can be read.
#[must_use]
pub fn kernel_udp_drops(port: u16) -> Option<u64> {
    udp_socket_stats(port).map(|s| s.drops)
}

/// A UDP socket as `/proc/net/udp` shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpSocketStats {
    /// Bytes waiting in its receive queue (the `rx_queue` column, hexadecimal).
    pub rx_queue_bytes: u64,
    /// Datagrams the kernel dropped on it (the last column).
    pub drops: u64,
}

/// The IPv4 UDP socket bound to `port`, if `/proc/net/udp` can be read.
#[must_use]
pub fn udp_socket_stats(port: u16) -> Option<UdpSocketStats> {
    parse_udp_socket_stats(&std::fs::read_to_string("/proc/net/udp").ok()?, port)
}

/// [`udp_socket_stats`] from the text of `/proc/net/udp`.
fn parse_udp_socket_stats(text: &str, port: u16) -> Option<UdpSocketStats> {
    let port_hex = format!(":{port:04X}");
    text.lines().skip(1).find_map(|l| {
        let fields: Vec<&str> = l.split_whitespace().collect();
        if !fields.get(1)?.ends_with(&port_hex) {
            return None;
        }
        let (_, rx_hex) = fields.get(4)?.split_once(':')?;
        Some(UdpSocketStats {
            rx_queue_bytes: u64::from_str_radix(rx_hex, 16).ok()?,
            drops: fields.last()?.parse().ok()?,
        })
    })
}

/// The machine's CPU time by state, summed over its cores, in clock ticks (the
/// first line of `/proc/stat`). On a virtual machine, `steal` is time a vCPU
/// was ready to run and the hypervisor ran something else: it shows as stalls
/// of whole milliseconds in any latency figure taken there.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CpuTimes {
    busy_ticks: u64,
    idle_ticks: u64,
    steal_ticks: u64,
}

/// Shares of the CPU time between two [`CpuTimes`] readings, percent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CpuShares {
    pub busy_pct: f64,
    pub idle_pct: f64,
    pub steal_pct: f64,
}

impl CpuTimes {
    /// The `cpu` line of `/proc/stat`'s text: user nice system idle iowait irq
    /// softirq steal (guest time is already part of user).
    #[must_use]
    pub fn parse(stat: &str) -> Option<Self> {
        let line = stat.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        let at = |i: usize| v.get(i).copied().unwrap_or(0);
        (v.len() >= 4).then(|| Self {
            busy_ticks: at(0) + at(1) + at(2) + at(5) + at(6),
            idle_ticks: at(3) + at(4),
            steal_ticks: at(7),
        })
    }

    /// This machine's, now (`None` where `/proc/stat` cannot be read).
    #[must_use]
    pub fn read() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The shares of the time from `earlier` to `self`.
    #[must_use]
    pub fn since(self, earlier: Self) -> CpuShares {
        let busy = self.busy_ticks.saturating_sub(earlier.busy_ticks) as f64;
        let idle = self.idle_ticks.saturating_sub(earlier.idle_ticks) as f64;
        let steal = self.steal_ticks.saturating_sub(earlier.steal_ticks) as f64;
        let total = (busy + idle + steal).max(1.0);
        CpuShares {
            busy_pct: 100.0 * busy / total,
            idle_pct: 100.0 * idle / total,
            steal_pct: 100.0 * steal / total,
        }
    }
}

/// One line for a benchmark's report: what the machine's CPUs did from
/// `earlier` to now.
#[must_use]
pub fn host_line(earlier: Option<CpuTimes>) -> String {
    match (earlier, CpuTimes::read()) {
        (Some(a), Some(b)) => {
            let s = b.since(a);
            format!(
                "host:    CPU time over the run {:.0} % busy, {:.0} % idle, {:.1} % stolen by the hypervisor (steal)",
                s.busy_pct, s.idle_pct, s.steal_pct
            )
        }
        _ => "host:    CPU time not available (no /proc/stat)".to_owned(),
    }
}

/// Resident set size of this process, bytes (`VmRSS` of `/proc/self/status`).
#[must_use]
pub fn rss_bytes() -> Option<u64> {
    Resident::of_self().rss_kib.map(|kib| kib * 1024)
}

/// A process's resident memory, KiB, from `/proc/PID/status`: all of it, and
/// its anonymous part (the heap, stacks) against the file-backed and shared
/// part (the binary's pages, SQLite's shared-memory index). `None` where
/// unread; the `_mib` readers give NaN there, for tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resident {
    pub rss_kib: Option<u64>,
    pub anon_kib: Option<u64>,
    pub file_kib: Option<u64>,
}

impl Resident {
    /// Of process `pid`.
    #[must_use]
    pub fn of(pid: u32) -> Self {
        Self::read(&pid.to_string())
    }

    /// Of this process.
    #[must_use]
    pub fn of_self() -> Self {
        Self::read("self")
    }

    fn read(proc_dir: &str) -> Self {
        Self::parse(
            &std::fs::read_to_string(format!("/proc/{proc_dir}/status")).unwrap_or_default(),
        )
    }

    fn parse(status: &str) -> Self {
        let kib = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
                .and_then(|rest| rest.split_whitespace().next()?.parse::<u64>().ok())
        };
        Self {
            rss_kib: kib("VmRSS"),
            anon_kib: kib("RssAnon"),
            file_kib: kib("RssFile").zip(kib("RssShmem")).map(|(f, s)| f + s),
        }
    }

    #[must_use]
    pub fn rss_mib(&self) -> f64 {
        mib(self.rss_kib)
    }

    #[must_use]
    pub fn anon_mib(&self) -> f64 {
        mib(self.anon_kib)
    }

    #[must_use]
    pub fn file_mib(&self) -> f64 {
        mib(self.file_kib)
    }
}

fn mib(kib: Option<u64>) -> f64 {
    kib.map_or(f64::NAN, |k| k as f64 / 1024.0)
}

/// The machine, for the record.
pub(crate) fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(0, std::num::NonZero::get);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_owned))
        .unwrap_or_else(|| "?".into());
    format!("{cores} cores, {cpu}, load average {load} at start")
}

/// What the latency clients need of a stream message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum StreamProbe<'a> {
    Fix {
        emitter: std::borrow::Cow<'a, str>,
        last_hit_t_ns: i64,
    },
    Missed {
        count: u64,
    },
    Other,
}

/// Reads a stream message's kind, and a fix's emitter and `last_hit_t_ns`,
/// from the fix message's fixed shape (it begins with its type and emitter
/// and ends with `last_hit_t_ns`, `records::FixRecord::write_stream_message`)
/// without parsing the rest; any other message, or a fix of another shape
/// (an escaped emitter id), goes through serde_json. The clients share the
/// daemon's two cores: at 20,000 fixes a second of some 700 bytes the soak's
/// client thread took a fifth of a core, a third of it in the parse.
pub(crate) fn probe_stream_message(text: &str) -> StreamProbe<'_> {
    const FIX_HEAD: &str = r#"{"type":"fix","emitter":""#;
    const LAST_HIT: &str = r#","last_hit_t_ns":"#;
    let fast = text.strip_prefix(FIX_HEAD).and_then(|rest| {
        let (emitter, _) = rest.split_once('"')?;
        if emitter.contains('\\') {
            return None;
        }
        let body = text.strip_suffix('}')?;
        let (_, tail) = body.rsplit_once(LAST_HIT)?;
        let last_hit_t_ns = tail.parse().ok()?;
        Some(StreamProbe::Fix {
            emitter: emitter.into(),
            last_hit_t_ns,
        })
    });
    fast.unwrap_or_else(|| probe_by_parsing(text))
}

/// [`probe_stream_message`] by parsing the whole message.
fn probe_by_parsing(text: &str) -> StreamProbe<'_> {
    #[derive(serde::Deserialize)]
    struct Probe<'a> {
        #[serde(rename = "type")]
        kind: &'a str,
        #[serde(borrow)]
        emitter: Option<std::borrow::Cow<'a, str>>,
        last_hit_t_ns: Option<i64>,
        count: Option<u64>,
    }
    match serde_json::from_str::<Probe<'_>>(text) {
        Ok(Probe {
            kind: "fix",
            emitter: Some(emitter),
            last_hit_t_ns: Some(last_hit_t_ns),
            ..
        }) => StreamProbe::Fix {
            emitter,
            last_hit_t_ns,
        },
        Ok(Probe {
            kind: "missed",
            count,
            ..
        }) => StreamProbe::Missed {
            count: count.unwrap_or(0),
        },
        _ => StreamProbe::Other,
    }
}

/// Traffic for `rate` hits/s over `duration_s` from `args`' fleet, shifted so no
/// hit is from the future, packed into datagrams.
fn traffic(
    rate: u64,
    duration_s: f64,
    datagram_bytes: usize,
    args: &FleetArgs,
) -> Result<(Config, Vec<Hit>, Vec<Datagram>, f64)> {
    anyhow::ensure!(
        rate > 0 && duration_s > 0.0,
        "rate and duration must be positive"
    );
    let wanted = rate as f64 * duration_s;
    let data_s = (wanted / (args.vessels.max(1) as f64 * HITS_PER_VESSEL_S)).max(30.0);
    eprintln!(
        "simulating {} vessels for {data_s:.0} s of data ({wanted:.0} hits wanted)",
        args.vessels
    );
    let scenario = fleet(args.vessels, data_s, args.seed)?;
    let mut hits = scenario.run().hits;
    // Send exactly `rate` hits per second: the data time runs `speed` times faster
    // than the wall clock.
    let span_s = match (hits.first(), hits.last()) {
        (Some(a), Some(b)) => (b.t_ns - a.t_ns) as f64 / 1e9,
        _ => anyhow::bail!("the fleet made no hits"),
    };
    let speed = (hits.len() as f64 / rate as f64 / span_s).recip();
    hits.truncate(wanted as usize);
    crate::feed::shift_for_replay(&mut hits, wall_clock_ns() + 500_000_000, speed);
    let mut config = scenario.config.clone();
    config.solver.method = args.method;
    anyhow::ensure!(args.shards <= 64, "--shards must be 0 (auto) or 1 to 64");
    config.server.engine_shards = args.engine_shards();
    if let Some(share) = args.shed_from_queue_share {
        config.server.shed_from_queue_share = crate::config::checked_shed_from_queue_share(share)
            .context("--shed-from-queue-share")?;
    }
    if let Some(one_in) = args.shed_max_one_in {
        config.server.shed_max_one_in =
            crate::config::checked_shed_max_one_in(one_in).context("--shed-max-one-in")?;
    }
    if args.unsigned {
        config.auth.allow_unauthenticated = true;
    } else {
        crate::auth::fill_missing_keys(
            &mut config.auth,
            &config.network,
            &mut ChaCha8Rng::seed_from_u64(args.seed),
        );
    }
    // One sender stands for every sensor, so the per-sensor and per-source rate
    // limits (sized for real sensors) are lifted well above the offered rate.
    let lifted = rate as f64 * 10.0;
    config.limits.sensor_max_hits_per_s = lifted;
    config.limits.sensor_burst_hits = lifted;
    config.limits.source_max_lines_per_s = lifted;
    config.limits.source_burst_lines = lifted;
    let datagrams = pack(&hits, &config, speed, datagram_bytes)?;
    Ok((config, hits, datagrams, speed))
}

/// Sends datagrams on their schedule from a thread, recording each one's send
/// instant (ns after `epoch`). Returns when all are sent.
fn send_thread(
    target: SocketAddr,
    datagrams: Arc<Vec<Datagram>>,
    sent_at_ns: Arc<Vec<AtomicU64>>,
    epoch: Instant,
    policy: crate::sched::Policy,
) -> std::thread::JoinHandle<Result<Duration>> {
    std::thread::spawn(move || {
        crate::sched::enter_or_warn(policy, "bench sender");
        let socket = std::net::UdpSocket::bind("127.0.0.1:0")?;
        let start = Instant::now();
        for (i, d) in datagrams.iter().enumerate() {
            let due = start + d.due;
            let now = Instant::now();
            if due > now + Duration::from_micros(200) {
                std::thread::sleep(due - now);
            }
            socket.send_to(&d.bytes, target)?;
            let t = u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
            sent_at_ns[i].store(t, Ordering::Relaxed);
        }
        Ok(start.elapsed())
    })
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    crate::cli::runtime()
}

fn loopback(mut config: Config) -> Config {
    let any = SocketAddr::from(([127, 0, 0, 1], 0));
    config.server.udp_addr = any;
    config.server.tcp_addr = any;
    config.server.http_addr = any;
    config.server.metrics_addr = any;
    config
}

pub(crate) fn today() -> String {
    // Days since the epoch to a civil date (Howard Hinnant's algorithm).
    let days = wall_clock_ns().div_euclid(86_400_000_000_000);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// How often `bench ingest` looks whether the engines have drained.
const INGEST_POLL: Duration = Duration::from_millis(2);
/// How long the counts must stand still, short of every hit sent, before
/// `bench ingest` gives up waiting (hits lost before the queue never arrive).
const INGEST_STALL: Duration = Duration::from_secs(5);

/// The daemon's counts and its socket's queue at one look, for [`ingest_drained`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct DrainLook {
    received: u64,
    processed: u64,
    queue_full: u64,
    /// Whether the socket's receive queue is empty (`false` when unknown).
    socket_empty: bool,
}

/// Whether the daemon has handled every one of `sent` hits, from two looks
/// one poll apart: every hit sent processed or dropped at a full queue, or,
/// when the kernel dropped some at the socket, every hit received handled
/// with nothing left in the socket, at both looks (so that a datagram read
/// from the socket but not yet counted as received is not missed).
fn ingest_drained(sent: u64, before: DrainLook, now: DrainLook) -> bool {
    let handled = |l: &DrainLook| l.processed.saturating_add(l.queue_full);
    let settled = |l: &DrainLook| l.socket_empty && handled(l) >= l.received;
    handled(&now) >= sent || (settled(&before) && settled(&now) && before == now)
}

/// `beamfix bench ingest`.
pub fn ingest(args: &IngestArgs) -> Result<()> {
    let (config, hits, datagrams, speed) =
        traffic(args.rate, args.duration_s, args.datagram_bytes, &args.fleet)?;
    let n_hits = hits.len() as u64;
    drop(hits);
    let rt = runtime()?;
    rt.block_on(async {
        let app = App::bind(loopback(config)).await?;
        let addrs = app.addrs();
        let metrics = app.metrics();
        let shutdown = tokio_util::sync::CancellationToken::new();
        let daemon = tokio::spawn(app.run(shutdown.clone()));
        let kernel_before = kernel_udp_drops(addrs.udp.port()).unwrap_or(0);
        let datagrams = Arc::new(datagrams);
        let stamps = Arc::new((0..datagrams.len()).map(|_| AtomicU64::new(0)).collect());
        let epoch = Instant::now();
        let cpu_before = CpuTimes::read();
        let sender = send_thread(
            addrs.udp,
            datagrams.clone(),
            stamps,
            epoch,
            crate::sched::Policy::Normal,
        );
        let udp = metrics.transport(crate::ingest::Transport::Udp);
        // Wait for the sender, then for the engines to drain (`ingest_drained`),
        // or for the counts to stand still for INGEST_STALL. Polled finely, so
        // that the sustained rate is not cut by the wait itself (at 100 ms a
        // poll, an engine that kept up with 200,000 hits/s for 10 s showed as
        // 198,000).
        while !sender.is_finished() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let send_elapsed = sender
            .join()
            .map_err(|_| anyhow::anyhow!("sender thread panicked"))??;
        let udp_port = addrs.udp.port();
        let look = || {
            let (received, processed, queue_full) = (
                udp.received.get(),
                udp.processed.get(),
                udp.queue_full.get(),
            );
            // The socket is read only once the daemon has handled all it received.
            let socket_empty = processed.saturating_add(queue_full) >= received
                && udp_socket_stats(udp_port).is_some_and(|s| s.rx_queue_bytes == 0);
            DrainLook {
                received,
                processed,
                queue_full,
                socket_empty,
            }
        };
        let mut before = look();
        let mut last_move = Instant::now();
        loop {
            let now = look();
            if ingest_drained(n_hits, before, now) {
                break;
            }
            if now.processed != before.processed {
                last_move = Instant::now();
            } else if last_move.elapsed() > INGEST_STALL {
                break;
            }
            before = now;
            tokio::time::sleep(INGEST_POLL).await;
        }
        let drain_elapsed = epoch.elapsed();
        let host = host_line(cpu_before);
        let kernel_after = kernel_udp_drops(addrs.udp.port()).unwrap_or(0);
        let received = udp.received.get();
        let processed = udp.processed.get();
        let queue_full = udp.queue_full.get();
        let fixes: u64 = [Method::Wls, Method::Paper]
            .iter()
            .map(|m| metrics.fixes.with_label_values(&[m.as_str()]).get())
            .sum();
        let shed = metrics
            .pending
            .with_label_values(&[crate::sweep::Pending::Shed.reason()])
            .get();
        let solve_mean_us = metrics.solve_seconds.get_sample_sum()
            / metrics.solve_seconds.get_sample_count().max(1) as f64
            * 1e6;
        shutdown.cancel();
        daemon.await.context("daemon task")??;
        println!("beamfix bench ingest — {} — {}", today(), machine());
        println!(
            "fleet: {} vessels, method {}, {} engine shard(s), data speed x{speed:.1}",
            args.fleet.vessels,
            args.fleet.method.as_str(),
            args.fleet.engine_shards()
        );
        println!(
            "offered: {n_hits} hits in {} datagrams over {:.2} s = {:.0} hits/s",
            datagrams.len(),
            send_elapsed.as_secs_f64(),
            n_hits as f64 / send_elapsed.as_secs_f64()
        );
        println!(
            "daemon:  received {received}, processed {processed}, dropped queue_full {queue_full}, \
             lost inside the daemon {}",
            received.saturating_sub(processed)
        );
        println!(
            "kernel:  {} datagrams dropped at the socket (≈{} hits); not received {}",
            kernel_after.saturating_sub(kernel_before),
            n_hits.saturating_sub(received),
            n_hits.saturating_sub(received)
        );
        println!(
            "engine:  {processed} hits in {:.2} s = {:.0} hits/s sustained (the last {:.0} ms \
             after the last send); {fixes} fixes; {shed} windows shed ({:.1} % of fixes and shed \
             windows); mean grouping+solve {solve_mean_us:.1} us per window",
            drain_elapsed.as_secs_f64(),
            processed as f64 / drain_elapsed.as_secs_f64(),
            drain_elapsed.saturating_sub(send_elapsed).as_secs_f64() * 1e3,
            shed as f64 / (fixes + shed).max(1) as f64 * 100.0
        );
        println!("{host}");
        Ok(())
    })
}

/// `beamfix bench latency`.
pub fn latency(args: &LatencyArgs) -> Result<()> {
    use futures_util::StreamExt;
    let (config, hits, datagrams, speed) =
        traffic(args.rate, args.duration_s, args.datagram_bytes, &args.fleet)?;
    // Which datagram carried each hit, by (emitter, t_ns).
    let mut carrier: HashMap<(String, i64), usize> = HashMap::with_capacity(hits.len());
    let mut k = 0;
    let mut left = datagrams.first().map_or(0, |d| d.hits);
    for h in &hits {
        while left == 0 {
            k += 1;
            left = datagrams.get(k).map_or(u32::MAX, |d| d.hits);
        }
        carrier.insert((h.emitter.as_str().to_owned(), h.t_ns), k);
        left -= 1;
    }
    let n_hits = hits.len();
    drop(hits);
    // The daemon's engines, the runtime's workers (the daemon's sockets and the
    // client) and the sender, all under one policy.
    let policy =
        crate::sched::Policy::checked(args.realtime_priority).context("--realtime-priority")?;
    let mut config = config;
    config.server.realtime_priority = args.realtime_priority;
    let rt = crate::sched::runtime(policy).context("start the async runtime")?;
    rt.block_on(async {
        let app = App::bind(loopback(config)).await?;
        let addrs = app.addrs();
        let metrics = app.metrics();
        let shutdown = tokio_util::sync::CancellationToken::new();
        let daemon = tokio::spawn(app.run(shutdown.clone()));
        let url = format!("ws://{}/api/v1/stream", addrs.http);
        // A modest read buffer: tungstenite zero-fills it before every read.
        let ws_config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
            .read_buffer_size(16 * 1024);
        let (mut ws, _) =
            tokio_tungstenite::connect_async_with_config(url, Some(ws_config), true).await?;
        let epoch = Instant::now();
        // The client records each fix's arrival; latencies are computed after.
        let client = tokio::spawn(async move {
            // Reserved at once: growing it (a copy of megabytes and fresh pages)
            // would stall the runtime worker the daemon's tasks share.
            let mut arrivals: Vec<(String, i64, u64)> = Vec::with_capacity(n_hits);
            let mut missed = 0_u64;
            while let Some(Ok(msg)) = ws.next().await {
                let tokio_tungstenite::tungstenite::Message::Text(text) = msg else {
                    continue;
                };
                let at = u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
                match probe_stream_message(text.as_str()) {
                    StreamProbe::Fix {
                        emitter,
                        last_hit_t_ns,
                    } => arrivals.push((emitter.into_owned(), last_hit_t_ns, at)),
                    StreamProbe::Missed { count } => missed += count,
                    StreamProbe::Other => {}
                }
            }
            (arrivals, missed)
        });
        let datagrams = Arc::new(datagrams);
        let stamps: Arc<Vec<AtomicU64>> =
            Arc::new((0..datagrams.len()).map(|_| AtomicU64::new(0)).collect());
        let cpu_before = CpuTimes::read();
        let sender = send_thread(
            addrs.udp,
            datagrams.clone(),
            stamps.clone(),
            epoch,
            policy,
        );
        while !sender.is_finished() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let send_elapsed = sender
            .join()
            .map_err(|_| anyhow::anyhow!("sender thread panicked"))??;
        let host = host_line(cpu_before);
        tokio::time::sleep(Duration::from_millis(500)).await;
        let publish = &metrics.hit_to_publish_seconds;
        let publish_mean_us = publish.get_sample_sum() / publish.get_sample_count().max(1) as f64 * 1e6;
        let publish_p99_us = histogram_quantile(publish, 0.99) * 1e6;
        let solve_p99_us = histogram_quantile(&metrics.solve_seconds, 0.99) * 1e6;
        shutdown.cancel();
        daemon.await.context("daemon task")??;
        let (arrivals, missed) = client.await.context("client task")?;
        // (sent, arrived) ns after the epoch, in arrival order.
        let timed: Vec<(u64, u64)> = arrivals
            .iter()
            .filter_map(|(e, t, at)| {
                let k = *carrier.get(&(e.clone(), *t))?;
                let sent = stamps[k].load(Ordering::Relaxed);
                (sent > 0).then_some((sent, *at))
            })
            .collect();
        if let Some(path) = &args.arrivals {
            use std::fmt::Write as _;
            let mut csv = String::from("sent_ms,arrived_ms,latency_ms\n");
            for (sent, at) in &timed {
                let ms = |ns: u64| ns as f64 / 1e6;
                let _ = writeln!(csv, "{:.3},{:.3},{:.3}", ms(*sent), ms(*at), ms(at.saturating_sub(*sent)));
            }
            std::fs::write(path, csv).with_context(|| format!("write {}", path.display()))?;
        }
        let mut latencies_ms: Vec<f64> = timed
            .iter()
            .map(|(sent, at)| at.saturating_sub(*sent) as f64 / 1e6)
            .collect();
        latencies_ms.sort_by(f64::total_cmp);
        println!("beamfix bench latency — {} — {}", today(), machine());
        println!(
            "fleet: {} vessels, method {}, {} engine shard(s), data speed x{speed:.1}; threads {policy}",
            args.fleet.vessels,
            args.fleet.method.as_str(),
            args.fleet.engine_shards()
        );
        println!(
            "offered: {n_hits} hits in {} datagrams over {:.2} s = {:.0} hits/s over UDP; one WebSocket client",
            datagrams.len(),
            send_elapsed.as_secs_f64(),
            n_hits as f64 / send_elapsed.as_secs_f64()
        );
        println!(
            "hit-to-WebSocket latency over {} fixes (ms): {}",
            latencies_ms.len(),
            percentiles(&latencies_ms, 3)
        );
        println!(
            "daemon side: receive-to-publish mean {publish_mean_us:.0} us, p99 <= {publish_p99_us:.0} us; \
             grouping+solve p99 <= {solve_p99_us:.0} us; the client was told it missed {missed} messages"
        );
        println!("{host}");
        Ok(())
    })
}

/// `beamfix bench memory`: for two fleet sizes, writes the fleet's hits to a file
/// and runs `beamfix bench memory-child` on it, a fresh process whose resident
/// memory grows only by what the engine keeps (no memory freed by the simulator
/// to hide in).
pub fn memory(args: &MemoryArgs) -> Result<()> {
    let big = args.vessels.max(4);
    let small = big / 4;
    let exe = std::env::current_exe().context("find the beamfix binary")?;
    let measure = |n: usize| -> Result<(u64, usize)> {
        let scenario = fleet(n, args.duration_s, 7)?;
        let hits = scenario.run().hits;
        let path = std::env::temp_dir().join(format!("beamfix-memory-{n}.ndjson"));
        {
            let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
            for h in &hits {
                serde_json::to_writer(&mut w, &HitRecord::new(h, &scenario.config.network))?;
                std::io::Write::write_all(&mut w, b"\n")?;
            }
            std::io::Write::flush(&mut w)?;
        }
        let output = std::process::Command::new(&exe)
            .args([
                "bench",
                "memory-child",
                "--method",
                args.method.as_str(),
                "--input",
            ])
            .arg(&path)
            .output()
            .context("run the measuring child")?;
        let _ = std::fs::remove_file(&path);
        anyhow::ensure!(
            output.status.success(),
            "child failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let text = String::from_utf8_lossy(&output.stdout);
        let mut parts = text.split_whitespace();
        let bytes = parts
            .next()
            .and_then(|b| b.parse().ok())
            .context("child output")?;
        let tracked = parts
            .next()
            .and_then(|b| b.parse().ok())
            .context("child output")?;
        Ok((bytes, tracked))
    };
    let (small_bytes, small_tracked) = measure(small)?;
    let (big_bytes, big_tracked) = measure(big)?;
    let per_vessel = (big_bytes as f64 - small_bytes as f64)
        / (big_tracked as f64 - small_tracked as f64).max(1.0);
    println!("beamfix bench memory — {} — {}", today(), machine());
    println!(
        "{small_tracked} tracked vessels: RSS +{:.1} MiB ({:.1} KiB each); {big_tracked}: +{:.1} MiB ({:.1} KiB each)",
        small_bytes as f64 / 1_048_576.0,
        small_bytes as f64 / 1024.0 / small_tracked.max(1) as f64,
        big_bytes as f64 / 1_048_576.0,
        big_bytes as f64 / 1024.0 / big_tracked.max(1) as f64,
    );
    println!(
        "memory per tracked vessel (slope between the two; {} s of traffic each, method {}, \
         track history of up to {} points): {:.1} KiB",
        args.duration_s,
        args.method.as_str(),
        crate::config::RawTracking::default().history_points,
        per_vessel / 1024.0
    );
    Ok(())
}

#[derive(Debug, Clone, clap::Args)]
pub struct MemoryChildArgs {
    /// Hits NDJSON to feed.
    #[arg(long)]
    pub input: std::path::PathBuf,
    #[arg(long, default_value = "paper")]
    pub method: Method,
}

/// `beamfix bench memory-child`: feeds a hit file to an engine, streaming, and
/// prints the resident memory growth in bytes and the vessels tracked.
pub fn memory_child(args: &MemoryChildArgs) -> Result<()> {
    use std::io::BufRead;
    let mut config = Config::from_toml(EMBEDDED_DEFAULT)?;
    config.solver.method = args.method;
    let config = Arc::new(config);
    let mut reader = std::io::BufReader::new(std::fs::File::open(&args.input)?);
    let mut decoder = crate::wire::Decoder::new();
    let mut line = Vec::with_capacity(256);
    let before = rss_bytes().context("read VmRSS")?;
    let mut engine = crate::engine::Engine::new(config.clone());
    let mut n = 0_i64;
    loop {
        line.clear();
        if reader.read_until(b'\n', &mut line)? == 0 {
            break;
        }
        let text = line.strip_suffix(b"\n").unwrap_or(&line);
        if let Ok(hit) = decoder.decode_line(text, &config.network) {
            engine.push(&hit, n, i64::MAX);
            n += 1;
        }
    }
    // The daemon keeps its latest snapshot (shared with REST) as well.
    let snapshot = engine.snapshot(n);
    let after = rss_bytes().context("read VmRSS")?;
    println!(
        "{} {}",
        after.saturating_sub(before),
        engine.active_vessels()
    );
    drop(snapshot);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ingest_has_drained_when_every_hit_sent_is_handled_or_the_socket_is_settled() {
        let look = |received, processed, queue_full, socket_empty| DrainLook {
            received,
            processed,
            queue_full,
            socket_empty,
        };
        let busy = look(900, 850, 0, false);
        // Every hit sent processed, or dropped at the full queue.
        assert!(ingest_drained(1000, busy, look(1000, 1000, 0, true)));
        assert!(ingest_drained(1000, busy, look(1000, 990, 10, true)));
        assert!(
            !ingest_drained(1000, busy, look(1000, 980, 10, true)),
            "ten to come"
        );
        // Some lost at the socket: everything received handled and nothing
        // waiting, at two looks alike.
        let settled = look(950, 950, 0, true);
        assert!(ingest_drained(1000, settled, settled));
        assert!(!ingest_drained(1000, busy, settled), "one look only");
        assert!(
            !ingest_drained(1000, look(940, 940, 0, true), settled),
            "the counts moved between the looks"
        );
        let waiting = look(950, 950, 0, false);
        assert!(
            !ingest_drained(1000, waiting, waiting),
            "datagrams in the socket"
        );
    }

    #[test]
    fn a_udp_socket_is_read_from_proc_net_udp_by_its_port() {
        let text = "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n\
            10362: 0100007F:EC09 00000000:0000 07 00000000:00000340 00:00000000 00000000     0        0 240972 2 00000000a313e477 17\n";
        assert_eq!(
            parse_udp_socket_stats(text, 0xEC09),
            Some(UdpSocketStats {
                rx_queue_bytes: 0x340,
                drops: 17
            })
        );
        assert_eq!(parse_udp_socket_stats(text, 0xEC0A), None);
    }

    #[test]
    fn a_small_fleet_makes_time_sorted_hits_for_every_vessel() {
        let scenario = fleet(5, 30.0, 3).expect("fleet");
        let hits = scenario.run().hits;
        assert!(hits.windows(2).all(|w| w[0].t_ns <= w[1].t_ns));
        let emitters: std::collections::HashSet<&str> =
            hits.iter().map(|h| h.emitter.as_str()).collect();
        assert_eq!(emitters.len(), 5);
    }

    #[test]
    fn packing_respects_the_datagram_size_and_keeps_every_hit() {
        let scenario = fleet(3, 20.0, 3).expect("fleet");
        let hits = scenario.run().hits;
        let d = pack(&hits, &scenario.config, 10.0, 400).expect("pack");
        assert!(d.iter().all(|x| x.bytes.len() <= 400));
        assert_eq!(d.iter().map(|x| x.hits as usize).sum::<usize>(), hits.len());
        let lines: usize = d.iter().map(|x| crate::wire::lines(&x.bytes).count()).sum();
        assert_eq!(lines, hits.len());
        assert!(d.windows(2).all(|w| w[0].due <= w[1].due));
    }

    #[test]
    fn the_latency_probe_reads_a_fix_as_parsing_it_would_and_parses_anything_else() {
        let fix = r#"{"type":"fix","emitter":"E-211000003-5","t_ns":1696328101336197478,"lat":49.2,"lon":8.38,"utm_zone":"32U","ellipse95":{"semi_major_m":0.29,"semi_minor_m":0.15,"orientation_deg":25.7},"sensors":["R6","R5"],"method":"wls","dof":4,"hits":8,"last_hit_t_ns":1696328101400000000}"#;
        let expected = StreamProbe::Fix {
            emitter: "E-211000003-5".into(),
            last_hit_t_ns: 1_696_328_101_400_000_000,
        };
        assert_eq!(probe_stream_message(fix), expected);
        assert_eq!(probe_by_parsing(fix), expected);
        // The message as the daemon writes it (`FixRecord::write_stream_message`).
        let track = crate::sim::track::Track::fixed(nalgebra::Vector2::new(60.0, -40.0), 0.4);
        let (config, _, real) = crate::evaluate::steady_window(track);
        let mut written = Vec::new();
        crate::records::FixRecord::new(&real, &config.network)
            .write_stream_message(real.t_ns + 1_234, &mut written);
        let written = String::from_utf8(written).expect("utf-8");
        let expected = StreamProbe::Fix {
            emitter: real.emitter.as_str().into(),
            last_hit_t_ns: real.t_ns + 1_234,
        };
        assert_eq!(probe_stream_message(&written), expected, "{written}");
        assert_eq!(probe_by_parsing(&written), expected, "{written}");
        // An escaped id is unescaped (by parsing), not cut at its quote.
        let escaped = r#"{"type":"fix","emitter":"E-\"q\"","t_ns":1,"last_hit_t_ns":-7}"#;
        assert_eq!(
            probe_stream_message(escaped),
            StreamProbe::Fix {
                emitter: "E-\"q\"".into(),
                last_hit_t_ns: -7
            }
        );
        // Fields in another order still parse.
        let reordered = r#"{"last_hit_t_ns":5,"type":"fix","emitter":"E-1"}"#;
        assert_eq!(
            probe_stream_message(reordered),
            StreamProbe::Fix {
                emitter: "E-1".into(),
                last_hit_t_ns: 5
            }
        );
        assert_eq!(
            probe_stream_message(r#"{"type":"missed","count":12,"reason":"coalesced"}"#),
            StreamProbe::Missed { count: 12 }
        );
        for other in [
            r#"{"type":"track","emitter":"E-1","t_ns":1}"#,
            r#"{"type":"fix","emitter":"E-1","t_ns":1}"#,
            r#"{"type":"fix","emitter":"E-1","last_hit_t_ns":"x"}"#,
            "not json",
        ] {
            assert_eq!(probe_stream_message(other), StreamProbe::Other, "{other}");
        }
    }

    #[test]
    fn quantiles_use_the_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(
            percentiles(&v, 1),
            "p50 50.0  p90 90.0  p99 99.0  p99.9 100.0  max 100.0"
        );
    }

    #[test]
    fn resident_memory_is_split_into_anonymous_and_file_backed_pages() {
        let status = "Name:\tbeamfix\nVmRSS:\t  307200 kB\nRssAnon:\t  296960 kB\n\
                      RssFile:\t    9216 kB\nRssShmem:\t    1024 kB\nVmSwap:\t0 kB\n";
        let r = Resident::parse(status);
        assert_eq!(
            (r.rss_kib, r.anon_kib, r.file_kib),
            (Some(307_200), Some(296_960), Some(10_240))
        );
        assert_eq!(
            (r.rss_mib(), r.anon_mib(), r.file_mib()),
            (300.0, 290.0, 10.0)
        );
        let unread = Resident::parse("");
        assert_eq!(
            (unread.rss_kib, unread.anon_kib, unread.file_kib),
            (None, None, None)
        );
        assert!(
            unread.rss_mib().is_nan() && unread.anon_mib().is_nan() && unread.file_mib().is_nan()
        );
    }

    #[test]
    fn cpu_shares_come_from_the_difference_of_two_proc_stat_readings() {
        // user nice system idle iowait irq softirq steal guest guest_nice
        let before =
            CpuTimes::parse("cpu  100 0 20 800 10 1 5 15 0 0\ncpu0 1 2 3 4\n").expect("cpu line");
        let after = CpuTimes::parse("cpu  150 10 30 900 14 3 10 45 7 0\n").expect("cpu line");
        let s = after.since(before);
        // busy +77 (user 50, nice 10, system 10, irq 2, softirq 5), idle +104
        // (idle 100, iowait 4), steal +30, of 211; guest is part of user.
        assert!((s.busy_pct - 100.0 * 77.0 / 211.0).abs() < 1e-9);
        assert!((s.idle_pct - 100.0 * 104.0 / 211.0).abs() < 1e-9);
        assert!((s.steal_pct - 100.0 * 30.0 / 211.0).abs() < 1e-9);
        assert_eq!(CpuTimes::parse("intr 5 6\n"), None);
        assert_eq!(CpuTimes::parse("cpu  1 x 3 4\n"), None);
    }
}
