//! The `beamfix` binary: parse the command line, set up logging, run a command,
//! map failure to a non-zero exit code.

use std::process::ExitCode;

use clap::Parser;

use beamfix::cli::{self, BenchCommand, Cli, Command};

/// mimalloc rather than glibc's malloc: the daemon allocates small strings and
/// events for every hit on several threads, and mimalloc halved its latency
/// tail (docs/dependencies.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
