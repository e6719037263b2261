//! The `beamfix` binary: parse the command line, set up logging, run a command,
//! map failure to a non-zero exit code.

use std::process::ExitCode;

use clap::Parser;

use beamfix::cli::{self, BenchCommand, Cli, Command};

/// mimalloc rather than glibc's malloc: the daemon allocates small strings and
/// events for every hit on several threads, and mimalloc halved its latency
/// tail (docs/dependencies.md).
#[cfg(not(feature = "heap-stats"))]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// With the `heap-stats` feature, mimalloc counted: the bytes the process holds
/// are `beamfix_heap_live_bytes` (a leak hunt's instrument, not a default).
#[cfg(feature = "heap-stats")]
#[global_allocator]
static ALLOCATOR: stats_alloc::StatsAlloc<mimalloc::MiMalloc> =
    stats_alloc::StatsAlloc::new(mimalloc::MiMalloc);

/// Bytes allocated and not yet freed by the whole process (`stats_alloc`
/// counts a reallocation's growth as allocated and its shrinking as freed).
#[cfg(feature = "heap-stats")]
fn heap_live_bytes() -> i64 {
    let s = ALLOCATOR.stats();
    i64::try_from(s.bytes_allocated).unwrap_or(i64::MAX)
        - i64::try_from(s.bytes_deallocated).unwrap_or(i64::MAX)
}

fn init_tracing(json: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("BEAMFIX_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    if json {
        builder.json().init();
    } else {
        builder.init();
    }
}

fn main() -> ExitCode {
    #[cfg(feature = "heap-stats")]
    beamfix::metrics::set_heap_reader(heap_live_bytes);
    let args = Cli::parse();
    init_tracing(args.log_json);
    let result = match &args.command {
        Command::Simulate(a) => cli::simulate(a),
        Command::Locate(a) => cli::locate(a),
        Command::Bench(BenchCommand::Accuracy(a)) => beamfix::evaluate::run_accuracy(a),
        Command::Bench(BenchCommand::Locate(a)) => cli::bench_locate(a),
        Command::Bench(BenchCommand::Ingest(a)) => beamfix::loadtest::ingest(a),
        Command::Bench(BenchCommand::Latency(a)) => beamfix::loadtest::latency(a),
        Command::Bench(BenchCommand::Memory(a)) => beamfix::loadtest::memory(a),
        Command::Bench(BenchCommand::MemoryChild(a)) => beamfix::loadtest::memory_child(a),
        Command::Bench(BenchCommand::Soak(a)) => beamfix::soak::soak(a),
        Command::Serve(a) => cli::serve(a),
        Command::Demo(a) => cli::demo(a),
        Command::Plan(c) => beamfix::plan::cli::run(c),
        Command::Replay(a) => beamfix::recording::command::replay(a),
        Command::Export(a) => beamfix::recording::command::export(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
