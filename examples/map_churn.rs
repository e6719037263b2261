//! Why the soak's memory steps up once after warm-up: `cargo run --release
//! --example map_churn [vessels]` (default 8334).
//!
//! The soak's traffic makes a new round of emitter ids every 60 s. Each round
//! lives three rounds in the per-emitter maps (the tracks expire 120 s after a
//! round ends), so the maps churn at a constant size. A `HashMap` (hashbrown)
//! marks a removed entry with a tombstone. When tombstones use up its spare
//! room and the live entries fill more than half of it, it doubles, once, and
//! rehashes in place from then on. This program runs that pattern and prints
//! the map's capacity each round (docs/soak.md, sixth session).

use std::collections::HashMap;

use anyhow::{Context, Result};

fn main() -> Result<()> {
    let vessels: usize = std::env::args()
        .nth(1)
        .map_or(Ok(8334), |s| s.parse().context("a count"))?;
    let id = |i: usize, round: usize| format!("E-B{i:06}-r{round}");
    let mut map: HashMap<String, u64> = HashMap::new();
    for round in 0..12 {
        for i in 0..vessels {
            map.insert(id(i, round), 0);
        }
        if let Some(old) = round.checked_sub(3) {
            for i in 0..vessels {
                map.remove(&id(i, old));
            }
        }
        println!(
            "round {round:2} (to {:3} s): {} live, capacity {}",
            60 * (round + 1),
            map.len(),
            map.capacity()
        );
    }
    Ok(())
}
