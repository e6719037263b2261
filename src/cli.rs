//! The commands: argument types and the file I/O around the pure core.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use crate::config::{Config, Method};
use crate::pipeline::{Output, Pipeline};
use crate::records::{FixRecord, HitRecord, NoFixRecord, TruthRecord};
use crate::sim::Scenario;
use crate::wire::Decoder;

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
    let out = scenario.run();
    let net = &scenario.config.network;
    let mut w = open_output(&args.output)?;
    for h in &out.hits {
        serde_json::to_writer(&mut w, &HitRecord::new(h, net))?;
        w.write_all(b"\n")?;
    }
    w.flush()?;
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
    let mut out_line = Vec::with_capacity(1024);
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
    loop {
        line.clear();
        if input.read_until(b'\n', &mut line)? == 0 {
            break;
        }
        summary.lines += 1;
        let n = summary.lines;
        let text = line.strip_suffix(b"\n").unwrap_or(&line);
        let text = text.strip_suffix(b"\r").unwrap_or(text);
        if text.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let hit = match decoder.decode_line(text, &pipeline.config().network) {
            Ok(h) => h,
            Err(e) => {
                reject(&mut summary, n, e.reason(), &e);
                continue;
            }
        };
        match pipeline.push(&hit) {
            Err(e) => reject(&mut summary, n, e.reason(), &e),
            Ok(out) => {
                summary.hits += 1;
                let net = &pipeline.config().network;
                match out {
                    Output::Fix(fix) => {
                        summary.fixes += 1;
                        out_line.clear();
                        FixRecord::new(&fix, net).write_line(&mut out_line);
                        output.write_all(&out_line)?;
                    }
                    Output::NoFix(nofix) => {
                        *summary.nofixes.entry(nofix.error.reason()).or_default() += 1;
                        if write_nofix {
                            serde_json::to_writer(&mut *output, &NoFixRecord::new(&nofix, net))?;
                            output.write_all(b"\n")?;
                        }
                    }
                    Output::Pending(p) => {
                        *summary.pending.entry(p.reason()).or_default() += 1;
                    }
                }
            }
        }
        if hit.t_ns > newest_ns {
            newest_ns = hit.t_ns;
        }
        if n % 4096 == 0 {
            pipeline.expire(newest_ns);
        }
    }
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
    let mut output = Vec::with_capacity(input.len() * 5);
    let started = std::time::Instant::now();
    let summary = locate_stream(&mut pipeline, &mut input.as_slice(), &mut output, true)?;
    let elapsed = started.elapsed().as_secs_f64();
    println!(
        "locate ({}): {} hits from {} vessels -> {} fixes, {} output bytes in {:.3} s: {:.0} hits/s, {:.0} fixes/s",
        method.as_str(),
        summary.hits,
        sc.vessels.len(),
        summary.fixes,
        output.len(),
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
