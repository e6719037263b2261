//! `beamfix replay` and `beamfix export`: arguments and the file handling around
//! [`super::replay`] and [`super::export`].

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::ExportWhat;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (SQLite) to replay.
    #[arg(long)]
    pub recording: PathBuf,
    /// Where the replayed fix and no-fix lines go (NDJSON, `-` for standard output);
    /// not written when omitted.
    #[arg(long)]
    pub output: Option<String>,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The recording (SQLite) to read.
    #[arg(long)]
    pub recording: PathBuf,
    /// First instant (data time) included: ns since the epoch or RFC 3339 UTC
    /// (`2023-10-03T10:15:00Z`); the beginning when omitted.
    #[arg(long, value_parser = super::parse_time_ns)]
    pub from: Option<i64>,
    /// First instant excluded, as `--from`; the end when omitted.
    #[arg(long, value_parser = super::parse_time_ns)]
    pub to: Option<i64>,
    /// Hit lines, or the recorded fix and no-fix lines.
    #[arg(long, value_enum, default_value = "fixes")]
    pub what: ExportWhat,
    /// NDJSON output, `-` for standard output.
    #[arg(long, default_value = "-")]
    pub output: String,
}

fn writer(path: &str) -> Result<Box<dyn std::io::Write>> {
    Ok(if path == "-" {
        Box::new(std::io::BufWriter::new(std::io::stdout().lock()))
    } else {
        Box::new(std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("cannot create {path}"))?,
        ))
    })
}

/// `beamfix replay`: fails (non-zero exit) when any line differs.
pub fn replay(args: &ReplayArgs) -> Result<()> {
    let mut out: Box<dyn std::io::Write> = match &args.output {
        Some(p) => writer(p)?,
        None => Box::new(std::io::sink()),
    };
    let s = super::replay(&args.recording, &mut *out)
        .with_context(|| format!("replay {}", args.recording.display()))?;
    tracing::info!(
        runs = s.runs,
        hits = s.hits,
        lines = s.outputs,
        identical = s.identical,
        mismatches = s.mismatches,
        gaps = s.gaps,
        "replay finished"
    );
    for e in &s.examples {
        tracing::warn!("mismatch: {e}");
    }
    anyhow::ensure!(
        s.mismatches == 0,
        "{} of the recorded lines were not reproduced ({} gaps in the recorded sequence)",
        s.mismatches,
        s.gaps
    );
    Ok(())
}

/// `beamfix export`.
pub fn export(args: &ExportArgs) -> Result<()> {
    let mut out = writer(&args.output)?;
    let n = super::export(
        &args.recording,
        args.what,
        args.from.unwrap_or(i64::MIN),
        args.to.unwrap_or(i64::MAX),
        &mut *out,
    )
    .with_context(|| format!("export {}", args.recording.display()))?;
    tracing::info!(records = n, "exported");
    Ok(())
}
