//! The commands: argument types and the file I/O around the pure core.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use crate::config::{Config, Method};
use crate::model::Hit;
use crate::pipeline::{Output, Pipeline};
use crate::records::{FixRecord, HitRecord, NoFixRecord, TruthRecord};
use crate::sim::Scenario;
use crate::wire::{Decoder, WireError};

#[derive(Debug, Parser)]
#[command(
    name = "beamfix",
    version,
    about = "GNSS-independent vessel positioning from radar-beam hit timestamps"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log as JSON lines instead of human-readable text.
    #[arg(long, global = true)]
    pub log_json: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a scenario: write the hits the MRDs would log, and the truth.
    Simulate(SimulateArgs),
    /// Turn a file of beam hits into a file of fixes.
    Locate(LocateArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run the positioning daemon: UDP/TCP/HTTP ingest, REST, WebSocket, metrics.
    Serve(ServeArgs),
    /// Run the daemon on the embedded Rhine scenario, fed live by the simulator
    /// over UDP and TCP.
    Demo(DemoArgs),
    /// Network planning: coverage maps, the expenditure model, sensor-set
    /// optimisation.
    #[command(subcommand)]
    Plan(crate::plan::cli::PlanCommand),
    /// Re-run a recording's hits through the pipeline and check that every
    /// recorded fix and no-fix comes out byte for byte.
    Replay(crate::recording::command::ReplayArgs),
    /// Write a time range of a recording (hits, or fixes and no-fixes) as NDJSON.
    Export(crate::recording::command::ExportArgs),
}

/// Listen addresses that override `[server]` (port 0 picks a free port).
#[derive(Debug, Args)]
pub struct ListenArgs {
    /// UDP hit ingest address.
    #[arg(long)]
    pub udp: Option<std::net::SocketAddr>,
    /// TCP hit ingest address.
    #[arg(long)]
    pub tcp: Option<std::net::SocketAddr>,
    /// HTTP API (REST, WebSocket, hit upload) address.
    #[arg(long)]
    pub http: Option<std::net::SocketAddr>,
    /// Prometheus metrics address.
    #[arg(long)]
    pub metrics: Option<std::net::SocketAddr>,
}

impl ListenArgs {
    /// Applies the given addresses to `config.server`.
    pub fn apply(&self, config: &mut Config) {
        let s = &mut config.server;
        if let Some(a) = self.udp {
            s.udp_addr = a;
        }
        if let Some(a) = self.tcp {
            s.tcp_addr = a;
        }
        if let Some(a) = self.http {
            s.http_addr = a;
        }
        if let Some(a) = self.metrics {
            s.metrics_addr = a;
        }
    }
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Service config (TOML, see config/beamfix.toml); the embedded default when
    /// omitted. `BEAMFIX_SECTION__KEY` environment variables override its keys.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub listen: ListenArgs,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    #[command(flatten)]
    pub listen: ListenArgs,
    /// Replay speed, times real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML); the embedded Rhine scenario when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Hits NDJSON, `-` for standard output.
    #[arg(long, default_value = "-")]
    pub output: String,
    /// Truth NDJSON (one line per beam-pointing instant).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Overrides the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overrides the scenario's duration, seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Send the hits to a running daemon (`udp://HOST:PORT` or `tcp://HOST:PORT`)
    /// in real time, shifted to start now, instead of writing them.
    #[arg(long)]
    pub send: Option<crate::feed::Target>,
    /// With `--send`: replay speed, times real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// With `--send`: sign each hit with the sensor keys of this daemon config
    /// (its `[auth.keys]`); without it, the scenario's own `[auth.keys]`, if any.
    #[arg(long)]
    pub keys_from: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct LocateArgs {
    /// Network config (or scenario) file; the embedded default when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Estimator; the config's `solver.method` when omitted.
    #[arg(long)]
    pub method: Option<Method>,
    /// Hits NDJSON, `-` for standard input.
    #[arg(long, default_value = "-")]
    pub input: String,
    /// Fixes NDJSON, `-` for standard output.
    #[arg(long, default_value = "-")]
    pub output: String,
    /// Write `nofix` records for windows that gave no position.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub nofix: bool,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Monte Carlo accuracy of both methods against the Cramér–Rao bound.
    Accuracy(crate::evaluate::AccuracyArgs),
    /// Throughput of `locate` (decode, group, solve, encode), single-threaded.
    Locate(LocateBenchArgs),
    /// Sustained UDP ingest rate on loopback, hits received vs processed.
    Ingest(crate::loadtest::IngestArgs),
    /// Hit-to-WebSocket latency on loopback at a fixed hit rate.
    Latency(crate::loadtest::LatencyArgs),
    /// Memory per tracked vessel (RSS growth with N vessels).
    Memory(crate::loadtest::MemoryArgs),
    /// (internal) One measurement of `bench memory`, in a fresh process.
    #[command(hide = true)]
    MemoryChild(crate::loadtest::MemoryChildArgs),
    /// The daemon as its own process on loopback for a bounded duration at a fixed
    /// rate: loss, latency and memory per interval (docs/soak.md).
    Soak(crate::soak::SoakArgs),
}

#[derive(Debug, Args)]
pub struct LocateBenchArgs {
    /// Copies of the Rhine scenario's vessels (each with its own emitter id).
    #[arg(long, default_value_t = 10)]
    pub fleet_copies: usize,
    /// Simulated seconds.
    #[arg(long, default_value_t = 1800.0)]
    pub duration_s: f64,
    #[arg(long)]
    pub method: Option<Method>,
    /// Also write the generated hits here, for `time beamfix locate --input FILE`.
    #[arg(long)]
    pub write_hits: Option<PathBuf>,
}

/// Loads a config file, or the embedded default.
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    match path {
        Some(p) => Config::from_path(p).with_context(|| format!("config {}", p.display())),
        None => Config::embedded_default().context("embedded default config"),
    }
}

fn open_output(path: &str) -> Result<Box<dyn Write>> {
    Ok(if path == "-" {
        Box::new(BufWriter::with_capacity(1 << 16, io::stdout().lock()))
    } else {
        Box::new(BufWriter::with_capacity(
            1 << 16,
            File::create(path).with_context(|| format!("cannot create {path}"))?,
        ))
    })
}

fn open_input(path: &str) -> Result<Box<dyn BufRead>> {
    Ok(if path == "-" {
        Box::new(BufReader::with_capacity(1 << 16, io::stdin().lock()))
    } else {
        Box::new(BufReader::with_capacity(
            1 << 16,
            File::open(path).with_context(|| format!("cannot open {path}"))?,
        ))
    })
}

pub fn simulate(args: &SimulateArgs) -> Result<()> {
    let text = match &args.scenario {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?
        }
        None => crate::config::EMBEDDED_DEFAULT.to_owned(),
    };
    let mut scenario = Scenario::from_toml(&text).context("scenario")?;
    if let Some(seed) = args.seed {
        scenario.simulation.seed = seed;
    }
    if let Some(d) = args.duration_s {
        anyhow::ensure!(d > 0.0 && d.is_finite(), "--duration-s must be positive");
        scenario.simulation.duration_s = d;
    }
    let mut out = scenario.run();
    let net = &scenario.config.network;
    if let Some(target) = args.send {
        anyhow::ensure!(
            args.speed > 0.0 && args.speed.is_finite(),
            "--speed must be positive"
        );
        let first_ns = out.hits.first().map_or(0, |h| h.t_ns);
        crate::feed::shift_for_replay(&mut out.hits, crate::app::wall_clock_ns(), args.speed);
        let shift = out.hits.first().map_or(0, |h| h.t_ns) - first_ns;
        for t in &mut out.truth {
            t.t_ns += shift;
        }
        let report = runtime()?.block_on(async {
            let shutdown = tokio_util::sync::CancellationToken::new();
            let token = shutdown.clone();
            tokio::spawn(async move {
                crate::app::shutdown_signal().await;
                token.cancel();
            });
            let keys = match &args.keys_from {
                Some(p) => Config::from_path(p).with_context(|| format!("{}", p.display()))?,
                None => scenario.config.clone(),
            };
            let mut signer = crate::auth::Signer::new(
                &keys.auth,
                &keys.network,
                net,
                u64::try_from(crate::app::wall_clock_ns() / 1000).unwrap_or(0),
            );
            let signer = signer.signs().then_some(&mut signer);
            if signer.is_none() {
                tracing::warn!("no sensor keys: sending unsigned hits");
            }
            crate::feed::send_signed(&out.hits, net, signer, |_| target, args.speed, &shutdown)
                .await
        })?;
        tracing::info!(?report, "sent");
    } else {
        let mut w = open_output(&args.output)?;
        for h in &out.hits {
            serde_json::to_writer(&mut w, &HitRecord::new(h, net))?;
            w.write_all(b"\n")?;
        }
        w.flush()?;
    }
    if let Some(path) = &args.truth {
        let mut w = open_output(&path.to_string_lossy())?;
        for t in &out.truth {
            serde_json::to_writer(&mut w, &TruthRecord::new(t, net))?;
            w.write_all(b"\n")?;
        }
        w.flush()?;
    }
    tracing::info!(
        hits = out.hits.len(),
        missed = out.missed,
        spurious = out.spurious,
        vessels = scenario.vessels.len(),
        "simulated"
    );
    Ok(())
}

/// The multi-threaded tokio runtime the benchmarks and tools run on (every
/// thread at the ordinary policy).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    crate::sched::runtime(crate::sched::Policy::Normal).context("start the async runtime")
}

/// The daemon's runtime: its workers under the policy of
/// `server.realtime_priority`, checked first so that a daemon that may not have
/// it stops here with the reason.
pub fn daemon_runtime(config: &Config) -> Result<tokio::runtime::Runtime> {
    let policy = crate::sched::Policy::checked(config.server.realtime_priority)
        .context("server.realtime_priority")?;
    crate::sched::runtime(policy).context("start the async runtime")
}

/// Loads a service config (or the embedded default) with environment overrides.
pub fn load_service_config(path: Option<&Path>) -> Result<Config> {
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (
            crate::config::EMBEDDED_DEFAULT.to_owned(),
            "embedded default".to_owned(),
        ),
    };
    Config::from_toml_with_env(&text, std::env::vars()).with_context(|| format!("config {name}"))
}

/// `beamfix serve`.
pub fn serve(args: &ServeArgs) -> Result<()> {
    let mut config = load_service_config(args.config.as_deref())?;
    args.listen.apply(&mut config);
    let runtime = daemon_runtime(&config)?;
    let result = runtime.block_on(async {
        let app = crate::app::App::bind(config).await?;
        let shutdown = tokio_util::sync::CancellationToken::new();
        let token = shutdown.clone();
        tokio::spawn(async move {
            crate::app::shutdown_signal().await;
            token.cancel();
        });
        app.run(shutdown).await
    });
    // Anything still running after the grace period is not waited for.
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    result
}

/// `beamfix demo`.
pub fn demo(args: &DemoArgs) -> Result<()> {
    anyhow::ensure!(
        args.speed > 0.0 && args.speed.is_finite(),
        "--speed must be positive"
    );
    let mut config = load_service_config(None)?;
    args.listen.apply(&mut config);
    let scenario = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).context("scenario")?;
    let runtime = daemon_runtime(&config)?;
    let result = runtime.block_on(crate::app::demo(config, scenario, args.speed));
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    result
}

/// Counts of one `locate` run, reported at the end.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct LocateSummary {
    pub lines: u64,
    pub hits: u64,
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
    pub fixes: u64,
    pub nofixes: std::collections::BTreeMap<&'static str, u64>,
    /// Accepted hits that completed no window, by why.
    pub pending: std::collections::BTreeMap<&'static str, u64>,
}

/// Bad lines reported individually before the rest are only counted.
const REPORTED_BAD_LINES: u64 = 100;

/// Bytes of output `locate` gathers before it writes them.
const OUTPUT_CHUNK_BYTES: usize = 1 << 16;
/// Lines after which `locate` forgets silent emitters, again and again.
const EXPIRE_EVERY_LINES: u64 = 4096;
/// Lines taken through each stage of `locate` together.
const LOCATE_BATCH_LINES: usize = 64;

/// Runs the pipeline over NDJSON hits; fixes go to `output`, bad lines to stderr.
pub fn locate_stream(
    pipeline: &mut Pipeline,
    input: &mut dyn BufRead,
    output: &mut dyn Write,
    write_nofix: bool,
) -> Result<LocateSummary> {
    let mut decoder = Decoder::new();
    let mut summary = LocateSummary::default();
    let mut line = Vec::with_capacity(256);
    // Output lines are gathered here and written a chunk at a time: one copy
    // fewer per line than a write each (a chunk bypasses the caller's buffer).
    let mut out_chunk = Vec::with_capacity(OUTPUT_CHUNK_BYTES + 1024);
    let mut newest_ns = i64::MIN;
    let mut bad = 0_u64;
    let mut reject =
        |summary: &mut LocateSummary, n: u64, reason: &'static str, msg: &dyn std::fmt::Display| {
            *summary.rejected.entry(reason).or_default() += 1;
            bad += 1;
            if bad <= REPORTED_BAD_LINES {
                eprintln!("line {n}: {msg}");
            } else if bad == REPORTED_BAD_LINES + 1 {
                eprintln!("(further bad lines are only counted)");
            }
        };
    // A batch of lines goes through each stage in turn (decoding, then
    // grouping and solving, then writing), so that each stage's code stays in
    // the instruction cache for the whole batch instead of the three evicting
    // one another at every line (docs/performance.md, eighteenth session).
    // Lines are reported, and the output written, in input order as before.
    let mut decoded: Vec<(u64, Result<Hit, WireError>)> = Vec::with_capacity(LOCATE_BATCH_LINES);
    let mut outputs: Vec<Output> = Vec::with_capacity(LOCATE_BATCH_LINES);
    let mut at_end = false;
    while !at_end {
        decoded.clear();
        while decoded.len() < LOCATE_BATCH_LINES {
            line.clear();
            if input.read_until(b'\n', &mut line)? == 0 {
                at_end = true;
                break;
            }
            summary.lines += 1;
            let text = line.strip_suffix(b"\n").unwrap_or(&line);
            let text = text.strip_suffix(b"\r").unwrap_or(text);
            if text.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let hit = decoder.decode_line(text, &pipeline.config().network);
            decoded.push((summary.lines, hit));
        }
        outputs.clear();
        for (n, hit) in &decoded {
            let hit = match hit {
                Ok(h) => h,
                Err(e) => {
                    reject(&mut summary, *n, e.reason(), e);
                    continue;
                }
            };
            match pipeline.push(hit) {
                Err(e) => reject(&mut summary, *n, e.reason(), &e),
                Ok(out) => {
                    summary.hits += 1;
                    outputs.push(out);
                }
            }
            if hit.t_ns > newest_ns {
                newest_ns = hit.t_ns;
            }
            if n.is_multiple_of(EXPIRE_EVERY_LINES) {
                pipeline.expire(newest_ns);
            }
        }
        let net = &pipeline.config().network;
        for out in &outputs {
            match out {
                Output::Fix(fix) => {
                    summary.fixes += 1;
                    FixRecord::new(fix, net).write_line(&mut out_chunk);
                }
                Output::NoFix(nofix) => {
                    *summary.nofixes.entry(nofix.error.reason()).or_default() += 1;
                    if write_nofix {
                        serde_json::to_writer(&mut out_chunk, &NoFixRecord::new(nofix, net))?;
                        out_chunk.push(b'\n');
                    }
                }
                Output::Pending(p) => {
                    *summary.pending.entry(p.reason()).or_default() += 1;
                }
            }
        }
        if out_chunk.len() >= OUTPUT_CHUNK_BYTES {
            output.write_all(&out_chunk)?;
            out_chunk.clear();
        }
    }
    output.write_all(&out_chunk)?;
    output.flush()?;
    Ok(summary)
}

/// The Rhine scenario with its vessels copied `copies` times, each copy with its
/// own emitter id and a different point along its track.
pub fn fleet_scenario(copies: usize, duration_s: f64) -> Result<Scenario> {
    let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT)?;
    sc.simulation.duration_s = duration_s;
    let originals = sc.vessels.clone();
    sc.vessels.clear();
    for c in 0..copies.max(1) {
        for v in &originals {
            let mut v = v.clone();
            v.emitter = crate::model::EmitterId::new(&format!("{}-{c}", v.emitter));
            v.start_offset_s += 37.0 * c as f64;
            sc.vessels.push(v);
        }
    }
    Ok(sc)
}

/// A writer that keeps only the count of the bytes written to it.
#[derive(Debug, Default)]
struct CountingSink {
    bytes: u64,
}

impl Write for CountingSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.bytes += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

pub fn bench_locate(args: &LocateBenchArgs) -> Result<()> {
    let sc = fleet_scenario(args.fleet_copies, args.duration_s)?;
    let out = sc.run();
    let net = &sc.config.network;
    let mut input = Vec::with_capacity(out.hits.len() * 80);
    for h in &out.hits {
        serde_json::to_writer(&mut input, &HitRecord::new(h, net))?;
        input.push(b'\n');
    }
    if let Some(path) = &args.write_hits {
        std::fs::write(path, &input).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let method = args.method.unwrap_or(sc.config.solver.method);
    let mut pipeline = Pipeline::new(sc.config.clone(), method);
    // The fixes go through the same 64 KiB buffer as `locate`'s file output,
    // into a sink that counts them: an in-memory Vec of the whole output (85 MB
    // for the default stream) would time the page faults of growing it.
    let mut output = BufWriter::with_capacity(1 << 16, CountingSink::default());
    let started = std::time::Instant::now();
    let summary = locate_stream(&mut pipeline, &mut input.as_slice(), &mut output, true)?;
    let elapsed = started.elapsed().as_secs_f64();
    let output = output
        .into_inner()
        .map_err(io::IntoInnerError::into_error)?;
    println!(
        "locate ({}): {} hits from {} vessels -> {} fixes, {} output bytes in {:.3} s: {:.0} hits/s, {:.0} fixes/s",
        method.as_str(),
        summary.hits,
        sc.vessels.len(),
        summary.fixes,
        output.bytes,
        elapsed,
        summary.hits as f64 / elapsed,
        summary.fixes as f64 / elapsed
    );
    Ok(())
}

pub fn locate(args: &LocateArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let method = args.method.unwrap_or(config.solver.method);
    let mut pipeline = Pipeline::new(config, method);
    let mut input = open_input(&args.input)?;
    let mut output = open_output(&args.output)?;
    let s = locate_stream(&mut pipeline, &mut *input, &mut *output, args.nofix)?;
    tracing::info!(
        lines = s.lines,
        hits = s.hits,
        fixes = s.fixes,
        rejected = ?s.rejected,
        nofix = ?s.nofixes,
        pending = ?s.pending,
        "locate finished"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::HitRecord;
    use crate::sim::Scenario;

    /// The Rhine scenario's hit lines over `duration_s`, its config, and the
    /// same lines with bad ones put in: a malformed line, an unknown sensor and
    /// a repeated hit (which the grouper rejects), some within one batch.
    fn rhine_lines(duration_s: f64) -> (Config, Vec<String>) {
        let mut scenario = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        scenario.simulation.duration_s = duration_s;
        let out = scenario.run();
        let net = &scenario.config.network;
        let mut lines: Vec<String> = out
            .hits
            .iter()
            .map(|h| serde_json::to_string(&HitRecord::new(h, net)).expect("hit line"))
            .collect();
        for at in [70, 300, 301, 1000] {
            let repeated = lines[at - 1].clone();
            lines.insert(at, repeated);
        }
        lines.insert(75, "not json".into());
        lines.insert(302, r#"{"sensor":"NOPE","emitter":"E-1","t_ns":1}"#.into());
        lines.insert(5, String::new());
        (scenario.config, lines)
    }

    #[test]
    fn batched_locate_writes_and_counts_what_a_hit_at_a_time_gives() {
        let (config, lines) = rhine_lines(300.0);
        assert!(lines.len() > 10 * LOCATE_BATCH_LINES, "{}", lines.len());
        let input = lines.join("\n") + "\n";

        let mut pipeline = Pipeline::new(config.clone(), config.solver.method);
        let mut out = Vec::new();
        let summary =
            locate_stream(&mut pipeline, &mut input.as_bytes(), &mut out, true).expect("locates");

        // The same lines one at a time, as `locate` took them before batching.
        let mut reference = Pipeline::new(config.clone(), config.solver.method);
        let mut decoder = Decoder::new();
        let mut expected = Vec::new();
        let (mut fixes, mut rejected, mut newest_ns) = (0, 0, i64::MIN);
        for (i, line) in lines.iter().enumerate() {
            let n = i as u64 + 1;
            if line.trim().is_empty() {
                continue;
            }
            let Ok(hit) = decoder.decode_line(line.as_bytes(), &config.network) else {
                rejected += 1;
                continue;
            };
            match reference.push(&hit) {
                Err(_) => rejected += 1,
                Ok(Output::Fix(fix)) => {
                    fixes += 1;
                    FixRecord::new(&fix, &config.network).write_line(&mut expected);
                }
                Ok(Output::NoFix(nofix)) => {
                    serde_json::to_writer(
                        &mut expected,
                        &NoFixRecord::new(&nofix, &config.network),
                    )
                    .expect("nofix line");
                    expected.push(b'\n');
                }
                Ok(Output::Pending(_)) => {}
            }
            newest_ns = newest_ns.max(hit.t_ns);
            if n.is_multiple_of(EXPIRE_EVERY_LINES) {
                reference.expire(newest_ns);
            }
        }
        assert!(fixes > 500, "{fixes} fixes");
        assert_eq!(summary.fixes, fixes);
        assert_eq!(summary.lines, lines.len() as u64);
        assert_eq!(summary.rejected.values().sum::<u64>(), rejected);
        assert_eq!(summary.rejected.get("duplicate"), Some(&4));
        assert_eq!(summary.rejected.get("malformed"), Some(&1));
        assert_eq!(summary.rejected.get("unknown_sensor"), Some(&1));
        assert!(out == expected, "the output differs from a line at a time");
    }
}
