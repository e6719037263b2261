//! The engine's live heap under the soak's traffic: rounds of new vessels that
//! come, are tracked and expire, as `beamfix bench soak` sends them.
//!
//! The soak reads the daemon's resident memory, which also holds what the
//! allocator keeps for reuse. This test counts the bytes the engine holds
//! (every allocation less every free, through a counting global allocator), so
//! a leak of a few bytes per vessel shows as a rise from one round to the next.

use std::alloc::System;
use std::sync::Arc;

use beamfix::app::{EXPIRE_EVERY, EXPIRE_STEP_VESSELS};
use beamfix::engine::{Engine, Snapshot};
use beamfix::model::EmitterId;
use stats_alloc::{StatsAlloc, INSTRUMENTED_SYSTEM};

#[global_allocator]
static ALLOCATOR: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Bytes allocated and not yet freed, by the whole process. (`stats_alloc`
/// counts a reallocation's growth in `bytes_allocated` and its shrinking in
/// `bytes_deallocated`.)
fn live_bytes() -> i64 {
    let s = ALLOCATOR.stats();
    i64::try_from(s.bytes_allocated).unwrap_or(i64::MAX)
        - i64::try_from(s.bytes_deallocated).unwrap_or(i64::MAX)
}

/// `live_bytes` counts the whole process, so the tests of this file run one at
/// a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Live bytes at the end of each round of `rounds`, each round the fleet's
/// `cycle_s` seconds of hits under emitter ids of its own, at the daemon's
/// cadence (`app::EngineDriver`): an expiry step of at most
/// `EXPIRE_STEP_VESSELS` every `EXPIRE_EVERY`, a snapshot every
/// `server.snapshot_interval`.
fn live_bytes_by_round(vessels: usize, cycle_s: f64, rounds: i64) -> Vec<i64> {
    let _alone = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let scenario = beamfix::loadtest::fleet(vessels, cycle_s, 7).expect("fleet");
    let hits = scenario.run().hits;
    let config = Arc::new(scenario.config.clone());
    let snapshot_every_ns =
        i64::try_from(config.server.snapshot_interval.as_nanos()).expect("interval");
    let expire_every_ns = i64::try_from(EXPIRE_EVERY.as_nanos()).expect("interval");
    let first_ns = hits.first().expect("hits").t_ns;
    let round_ns = hits.last().expect("hits").t_ns - first_ns + 1_000_000;
    let mut engine = Engine::new(config);
    let mut published = Arc::new(Snapshot::default());
    let mut next_expiry_ns = first_ns + expire_every_ns;
    let mut next_snapshot_ns = first_ns + snapshot_every_ns;
    let before = live_bytes();
    let mut by_round = Vec::new();
    for round in 0..rounds {
        for h in &hits {
            let mut hit = h.clone();
            hit.t_ns += round * round_ns;
            if round > 0 {
                hit.emitter = EmitterId::new(&format!("{}-r{round}", h.emitter.as_str()));
            }
            // The hits arrive as they are stamped: process time is data time.
            let now_ns = hit.t_ns;
            while now_ns >= next_expiry_ns {
                while engine
                    .expire_step(next_expiry_ns, next_expiry_ns, EXPIRE_STEP_VESSELS)
                    .more
                {}
                next_expiry_ns += expire_every_ns;
            }
            if now_ns >= next_snapshot_ns {
                let snapshot = Arc::new(engine.snapshot(next_snapshot_ns));
                engine.recycle(std::mem::replace(&mut published, snapshot));
                next_snapshot_ns += snapshot_every_ns;
            }
            let _ = engine.push(&hit, now_ns, now_ns);
        }
        by_round.push(live_bytes() - before);
    }
    by_round
}

#[test]
fn the_engines_live_heap_holds_flat_while_rounds_of_new_vessels_come_and_expire() {
    // Rounds of 60 s, tracks expiring after 120 s (the default): the fleet the
    // engine holds grows for three rounds and then holds.
    let vessels = 40;
    let by_round = live_bytes_by_round(vessels, 60.0, 7);
    let settled = by_round[3];
    assert!(
        by_round[0] < settled,
        "the fleet's state should grow as its first rounds overlap: {by_round:?}"
    );
    // Later rounds hold as many vessels give or take a few (a round's last
    // expiry falls at a slightly different point of it), so the held state
    // varies by about 1 %; a leak adds up round after round.
    let bound = settled + settled / 50;
    assert!(
        by_round[4..].iter().all(|b| *b < bound),
        "live heap by round (bytes), settled at round 3: {by_round:?}"
    );
}

/// The figures of docs/performance.md (ninth session): `cargo test --release --test heap -- --ignored
/// --nocapture` (300 vessels, ten rounds).
#[test]
#[ignore = "a measurement; run in release"]
fn live_heap_by_round_of_a_larger_fleet() {
    let vessels = 300;
    for (round, bytes) in live_bytes_by_round(vessels, 60.0, 10).iter().enumerate() {
        #[allow(clippy::cast_precision_loss)] // bytes to MiB, for reading
        let mib = *bytes as f64 / 1_048_576.0;
        eprintln!("round {round}: {mib:.3} MiB live, {bytes} bytes");
    }
}
