//! Loopback benchmarks (placeholder until the harness lands).

#[derive(Debug, clap::Args)]
pub struct IngestArgs {}
#[derive(Debug, clap::Args)]
pub struct LatencyArgs {}
#[derive(Debug, clap::Args)]
pub struct MemoryArgs {}
pub fn ingest(_: &IngestArgs) -> anyhow::Result<()> {
    anyhow::bail!("not yet")
}
pub fn latency(_: &LatencyArgs) -> anyhow::Result<()> {
    anyhow::bail!("not yet")
}
pub fn memory(_: &MemoryArgs) -> anyhow::Result<()> {
    anyhow::bail!("not yet")
}
