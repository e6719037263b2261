//! The daemon's state machine (pure, synchronous, clock-free): the core's
//! [`Pipeline`] for grouping and solving, the [`Tracker`] over its fixes, sensor
//! status, and what each vessel last produced, with cheap snapshots of it all for
//! the REST API and new WebSocket clients.
//!
//! One engine thread owns an `Engine` (see `app`); nothing else mutates it, so
//! nothing here locks. Process time (`now_ns`) is an argument; data time is the
//! hits' own.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use crate::config::Config;
use crate::deadline::Deadlines;
use crate::model::{EmitterId, Hit};
use crate::pipeline::{Fix, NoFix, Output, Pipeline};
use crate::sensor_status::{SensorStatus, SensorView};
use crate::sweep::{Pending, Rejection};
use crate::tracker::{Estimate, History, Measurement, Tracker, UpdateKind, VesselTrack};

/// Rejection label of a hit stamped too far ahead of the wall clock.
pub const REASON_AHEAD_OF_CLOCK: &str = "ahead_of_clock";

/// What one hit led to.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Rejected(Rejection),
    /// The hit is stamped more than `server.max_clock_ahead` after the wall clock:
    /// its sensor's clock is wrong. Accepting it would make it its emitter's newest
    /// hit and every true hit after it "too late".
    AheadOfClock {
        ahead_ms: i64,
    },
    Pending(Pending),
    /// A fix of `emitter`, now its [`Engine::last_fix`]; `track` says what it did
    /// to the vessel's track.
    Fix {
        emitter: EmitterId,
        track: UpdateKind,
    },
    /// A window of `emitter` gave no fix, now its [`Engine::last_nofix`].
    NoFix {
        emitter: EmitterId,
    },
}

/// What the engine remembers of a vessel besides its track.
#[derive(Debug, Clone, Default)]
struct VesselState {
    last_fix: Option<Arc<Fix>>,
    last_nofix: Option<Arc<NoFix>>,
    fixes: u64,
    nofixes: u64,
    last_activity_ns: i64,
    /// Listed in `Engine::dirty` since the last snapshot.
    dirty: bool,
    /// The instant this vessel is queued at in `Engine::deadlines`.
    queued_ns: i64,
}

/// The state of `emitter`, made if it is new and queued to expire `limit_ns`
/// after `now_ns` (its activity now).
fn vessel<'a>(
    vessels: &'a mut HashMap<EmitterId, VesselState>,
    deadlines: &mut Deadlines<EmitterId>,
    emitter: &EmitterId,
    now_ns: i64,
    limit_ns: i64,
) -> &'a mut VesselState {
    vessels.entry(emitter.clone()).or_insert_with(|| {
        let queued_ns = now_ns.saturating_add(limit_ns);
        deadlines.schedule(emitter.clone(), queued_ns);
        VesselState {
            queued_ns,
            ..VesselState::default()
        }
    })
}

/// A vessel as the REST API and new WebSocket clients see it.
#[derive(Debug, Clone)]
pub struct VesselSnapshot {
    pub emitter: EmitterId,
    pub last_fix: Option<Arc<Fix>>,
    pub last_nofix: Option<Arc<NoFix>>,
    pub fixes: u64,
    pub nofixes: u64,
    pub track: Option<TrackSnapshot>,
}

/// A track at snapshot time.
#[derive(Debug, Clone)]
pub struct TrackSnapshot {
    pub estimate: Estimate,
    /// Process time of its last update, ns.
    pub updated_at_ns: i64,
    pub updates: u64,
    /// Shares its sealed chunks with the live track: cheap to take.
    pub history: History,
}

impl TrackSnapshot {
    fn of(track: &VesselTrack) -> Self {
        Self {
            estimate: track.estimate,
            updated_at_ns: track.updated_at_ns,
            updates: track.updates,
            history: track.history.clone(),
        }
    }
}

/// Everything at one instant. Vessels are shared between snapshots: only those
/// that changed are rebuilt.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// Process time the snapshot was taken, ns.
    pub taken_at_ns: i64,
    /// By emitter id (cheap to clone: the ids are shared).
    pub vessels: Arc<BTreeMap<EmitterId, Arc<VesselSnapshot>>>,
    pub sensors: Vec<SensorView>,
}

/// One view of the snapshots of every engine shard: their vessels are disjoint
/// (each emitter belongs to one shard) and their sensor counts add up.
#[must_use]
pub fn merge(parts: &[Arc<Snapshot>]) -> Arc<Snapshot> {
    match parts {
        [] => Arc::default(),
        [one] => one.clone(),
        [first, rest @ ..] => {
            let mut vessels = BTreeMap::clone(&first.vessels);
            let mut sensors = first.sensors.clone();
            let mut taken_at_ns = first.taken_at_ns;
            for part in rest {
                taken_at_ns = taken_at_ns.min(part.taken_at_ns);
                for (k, v) in part.vessels.iter() {
                    vessels.insert(k.clone(), v.clone());
                }
                for (s, p) in sensors.iter_mut().zip(&part.sensors) {
                    s.hits_total += p.hits_total;
                    s.rate_hz += p.rate_hz;
                    s.online |= p.online;
                    s.last_received_age_ns = match (s.last_received_age_ns, p.last_received_age_ns)
                    {
                        (Some(a), Some(b)) => Some(a.min(b)),
                        (a, b) => a.or(b),
                    };
                    s.last_hit_t_ns = s.last_hit_t_ns.max(p.last_hit_t_ns);
                    s.health = s.health.worse(p.health);
                }
            }
            Arc::new(Snapshot {
                taken_at_ns,
                vessels: Arc::new(vessels),
                sensors,
            })
        }
    }
}

/// The pipeline, tracker and sensor status of one daemon.
#[derive(Debug)]
pub struct Engine {
    config: Arc<Config>,
    pipeline: Pipeline,
    tracker: Tracker,
    sensors: SensorStatus,
    vessels: HashMap<EmitterId, VesselState>,
    /// When vessels without a track may expire.
    deadlines: Deadlines<EmitterId>,
    /// Vessels changed since the last snapshot (each listed once, by its flag).
    dirty: Vec<EmitterId>,
    removed: Vec<EmitterId>,
    /// Vessels still to rebuild in the snapshot round under way.
    round: Vec<EmitterId>,
    round_open: bool,
    published: Arc<BTreeMap<EmitterId, Arc<VesselSnapshot>>>,
    newest_hit_ns: Option<i64>,
    /// Data time of the last expiry that made the pipeline forget emitters, until
    /// taken (the recording keeps it, for replay).
    core_expired_at_ns: Option<i64>,
}

impl Engine {
    #[must_use]
    pub fn new(config: Arc<Config>) -> Self {
        let offline_after_ns =
            i64::try_from(config.server.sensor_offline_after.as_nanos()).unwrap_or(i64::MAX);
        Self {
            pipeline: Pipeline::new(Config::clone(&config), config.solver.method),
            tracker: Tracker::new(config.tracking.clone()),
            sensors: SensorStatus::new(config.network.len(), offline_after_ns),
            vessels: HashMap::new(),
            deadlines: Deadlines::default(),
            dirty: Vec::new(),
            removed: Vec::new(),
            round: Vec::new(),
            round_open: false,
            published: Arc::default(),
            newest_hit_ns: None,
            core_expired_at_ns: None,
            config,
        }
    }

    #[must_use]
    pub fn config(&self) -> &Arc<Config> {
        &self.config
    }

    /// Feeds one decoded hit, received at process time `now_ns` when the wall
    /// clock read `wall_ns` (ns since the epoch).
    pub fn push(&mut self, hit: &Hit, now_ns: i64, wall_ns: i64) -> Step {
        self.sensors.record(hit.sensor, now_ns, hit.t_ns);
        let ahead_ns = hit.t_ns.saturating_sub(wall_ns);
        if ahead_ns > self.config.server.max_clock_ahead_ns {
            return Step::AheadOfClock {
                ahead_ms: ahead_ns / 1_000_000,
            };
        }
        self.newest_hit_ns = Some(self.newest_hit_ns.map_or(hit.t_ns, |t| t.max(hit.t_ns)));
        match self.pipeline.push(hit) {
            Err(rejection) => Step::Rejected(rejection),
            Ok(Output::Pending(pending)) => Step::Pending(pending),
            Ok(Output::Fix(fix)) => {
                let emitter = fix.emitter.clone();
                let track = self
                    .tracker
                    .update(&emitter, &Measurement::from_fix(&fix), now_ns);
                let v = vessel(
                    &mut self.vessels,
                    &mut self.deadlines,
                    &emitter,
                    now_ns,
                    self.config.tracking.expire_after_ns,
                );
                v.fixes += 1;
                v.last_activity_ns = now_ns;
                v.last_fix = Some(Arc::new(fix));
                if !v.dirty {
                    v.dirty = true;
                    self.dirty.push(emitter.clone());
                }
                Step::Fix { emitter, track }
            }
            Ok(Output::NoFix(nofix)) => {
                let emitter = nofix.emitter.clone();
                let v = vessel(
                    &mut self.vessels,
                    &mut self.deadlines,
                    &emitter,
                    now_ns,
                    self.config.tracking.expire_after_ns,
                );
                v.nofixes += 1;
                v.last_activity_ns = now_ns;
                v.last_nofix = Some(Arc::new(nofix));
                if !v.dirty {
                    v.dirty = true;
                    self.dirty.push(emitter.clone());
                }
                Step::NoFix { emitter }
            }
        }
    }

    /// The newest fix of a vessel.
    #[must_use]
    pub fn last_fix(&self, emitter: &EmitterId) -> Option<&Fix> {
        self.vessels.get(emitter)?.last_fix.as_deref()
    }

    /// The newest no-fix of a vessel.
    #[must_use]
    pub fn last_nofix(&self, emitter: &EmitterId) -> Option<&NoFix> {
        self.vessels.get(emitter)?.last_nofix.as_deref()
    }

    /// The current track of a vessel.
    #[must_use]
    pub fn track(&self, emitter: &EmitterId) -> Option<&VesselTrack> {
        self.tracker.get(emitter)
    }

    #[must_use]
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Vessels with a live track.
    #[must_use]
    pub fn active_vessels(&self) -> usize {
        self.tracker.len()
    }

    /// Emitters whose grouping state was evicted at `limits.max_emitters`.
    #[must_use]
    pub fn evicted_emitters(&self) -> u64 {
        self.pipeline.evicted_emitters()
    }

    #[must_use]
    pub fn sensors_online(&self, now_ns: i64) -> usize {
        self.sensors.online(now_ns)
    }

    /// Forgets vessels silent for `tracking.expire_after` of process time and lets
    /// the core forget silent emitters; returns the vessels removed.
    ///
    /// The core's expiry runs on data time: the newest hit time seen, but never
    /// more than `server.max_clock_ahead` past `wall_ns`, so one sensor with a clock
    /// far in the future cannot make every other emitter look silent.
    pub fn expire(&mut self, now_ns: i64, wall_ns: i64) -> Vec<EmitterId> {
        if let Some(newest) = self.newest_hit_ns {
            let cap = wall_ns.saturating_add(self.config.server.max_clock_ahead_ns);
            if self.pipeline.expire(newest.min(cap)) > 0 {
                self.core_expired_at_ns = Some(newest.min(cap));
            }
        }
        // A vessel whose track expired goes with it (its tombstone is sent);
        // one without a track goes when it has been silent as long.
        let mut gone = self.tracker.expire(now_ns);
        for emitter in &gone {
            self.vessels.remove(emitter);
        }
        let limit = self.config.tracking.expire_after_ns;
        let tracker = &self.tracker;
        self.deadlines.expire(
            &mut self.vessels,
            now_ns,
            |v| &mut v.queued_ns,
            |emitter, v| {
                Some(if tracker.get(emitter).is_some() {
                    // Goes with its track; looked at again a timeout from now.
                    now_ns.saturating_add(limit)
                } else {
                    v.last_activity_ns.saturating_add(limit)
                })
            },
            |emitter, _| gone.push(emitter),
        );
        // A removed vessel still listed as dirty is skipped by the snapshot.
        self.removed.extend(gone.iter().cloned());
        gone
    }

    /// The data time at which the last [`Engine::expire`] made the pipeline forget
    /// emitters, once: replaying the same expiry between the same hits gives the
    /// same fixes.
    pub fn take_core_expiry(&mut self) -> Option<i64> {
        self.core_expired_at_ns.take()
    }

    /// A snapshot at process time `now_ns`, rebuilding only vessels that changed.
    pub fn snapshot(&mut self, now_ns: i64) -> Snapshot {
        loop {
            if let Some(s) = self.snapshot_step(now_ns, usize::MAX) {
                return s;
            }
        }
    }

    /// One step of building a snapshot: rebuilds at most `budget` changed vessels
    /// and returns the snapshot once every vessel that had changed when the round
    /// began is rebuilt. Taking a snapshot in steps between hits keeps its cost
    /// from delaying the hits that arrive meanwhile.
    pub fn snapshot_step(&mut self, now_ns: i64, budget: usize) -> Option<Snapshot> {
        if !self.round_open {
            self.round_open = true;
            std::mem::swap(&mut self.round, &mut self.dirty);
            if !self.removed.is_empty() {
                let map = Arc::make_mut(&mut self.published);
                for e in self.removed.drain(..) {
                    map.remove(&e);
                }
            }
        }
        if !self.round.is_empty() {
            // Copies the map once per round (the last snapshot still shares it);
            // later steps of the round find it unshared.
            let map = Arc::make_mut(&mut self.published);
            for _ in 0..budget {
                let Some(e) = self.round.pop() else {
                    break;
                };
                let Some(v) = self.vessels.get_mut(&e) else {
                    continue;
                };
                v.dirty = false;
                let snapshot = VesselSnapshot {
                    emitter: e.clone(),
                    last_fix: v.last_fix.clone(),
                    last_nofix: v.last_nofix.clone(),
                    fixes: v.fixes,
                    nofixes: v.nofixes,
                    track: self.tracker.get(&e).map(TrackSnapshot::of),
                };
                map.insert(e, Arc::new(snapshot));
            }
        }
        if !self.round.is_empty() {
            return None;
        }
        self.round_open = false;
        Some(Snapshot {
            taken_at_ns: now_ns,
            vessels: self.published.clone(),
            sensors: self
                .sensors
                .views(now_ns)
                .map(|mut v| {
                    v.health = self.pipeline.integrity().health(v.sensor);
                    v
                })
                .collect(),
        })
    }

    /// The integrity monitor's view of every sensor, in network order.
    pub fn sensor_health(&self) -> impl Iterator<Item = crate::integrity::SensorHealth> + '_ {
        self.pipeline.integrity().healths()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Scenario;

    fn rhine() -> (Arc<Config>, Vec<Hit>) {
        let mut scenario = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        scenario.simulation.duration_s = 60.0;
        let out = scenario.run();
        (Arc::new(scenario.config), out.hits)
    }

    #[test]
    fn simulated_traffic_gives_tracks_for_every_vessel() {
        let (config, hits) = rhine();
        let mut engine = Engine::new(config);
        let mut fixes = 0_u64;
        for (i, h) in hits.iter().enumerate() {
            if let Step::Fix { .. } = engine.push(h, i as i64, i64::MAX) {
                fixes += 1;
            }
        }
        assert!(
            fixes > hits.len() as u64 / 2,
            "{fixes} fixes from {} hits",
            hits.len()
        );
        assert_eq!(engine.active_vessels(), 3);
        let snap = engine.snapshot(hits.len() as i64);
        assert_eq!(snap.vessels.len(), 3);
        let total: u64 = snap.vessels.values().map(|v| v.fixes).sum();
        assert_eq!(total, fixes);
        let sensor_hits: u64 = snap.sensors.iter().map(|s| s.hits_total).sum();
        assert_eq!(sensor_hits, hits.len() as u64);
    }

    #[test]
    fn a_hit_from_the_future_is_rejected_and_does_not_block_its_emitter() {
        let (config, hits) = rhine();
        let mut engine = Engine::new(config);
        let wall = hits.last().map_or(0, |h| h.t_ns);
        let mut fixes_after = 0;
        for (i, h) in hits.iter().enumerate() {
            if i == 100 {
                let mut bad = h.clone();
                bad.t_ns += 3_600_000_000_000;
                assert!(matches!(
                    engine.push(&bad, 0, wall),
                    Step::AheadOfClock { .. }
                ));
            }
            if let Step::Fix { .. } = engine.push(h, 0, wall) {
                if i > 100 {
                    fixes_after += 1;
                }
            }
        }
        assert!(fixes_after > 100, "{fixes_after} fixes after the bad hit");
    }

    #[test]
    fn shards_merge_into_one_view() {
        let (config, hits) = rhine();
        let mut whole = Engine::new(config.clone());
        let mut shards = [Engine::new(config.clone()), Engine::new(config)];
        for h in &hits {
            whole.push(h, 0, i64::MAX);
            let k = crate::ingest::shard_of(h.emitter.as_str(), 2);
            shards[k].push(h, 0, i64::MAX);
        }
        let parts = [
            Arc::new(shards[0].snapshot(0)),
            Arc::new(shards[1].snapshot(0)),
        ];
        assert!(
            parts.iter().all(|p| !p.vessels.is_empty()),
            "both shards used"
        );
        let merged = merge(&parts);
        let single = whole.snapshot(0);
        assert_eq!(merged.vessels.len(), single.vessels.len());
        for (k, v) in single.vessels.iter() {
            assert_eq!(merged.vessels[k].fixes, v.fixes, "{k}");
        }
        let hits_of = |s: &Snapshot| s.sensors.iter().map(|x| x.hits_total).collect::<Vec<_>>();
        assert_eq!(hits_of(&merged), hits_of(&single));
    }

    #[test]
    fn a_snapshot_taken_in_steps_equals_one_taken_at_once() {
        let (config, hits) = rhine();
        let mut stepped = Engine::new(config.clone());
        let mut whole = Engine::new(config);
        let mut steps = 0;
        let mut last = None;
        for (i, h) in hits.iter().enumerate() {
            stepped.push(h, 0, i64::MAX);
            whole.push(h, 0, i64::MAX);
            // One vessel per step, interleaved with hits: vessels changed after
            // the round began wait for the next round.
            if let Some(s) = stepped.snapshot_step(i as i64, 1) {
                last = Some(s);
            }
            steps += 1;
        }
        assert!(steps > 0 && last.is_some());
        let stepped_final = stepped.snapshot(0);
        let whole_final = whole.snapshot(0);
        assert_eq!(stepped_final.vessels.len(), whole_final.vessels.len());
        for (k, v) in whole_final.vessels.iter() {
            let s = &stepped_final.vessels[k];
            assert_eq!(s.fixes, v.fixes, "{k}");
            assert_eq!(
                s.track.as_ref().map(|t| t.updates),
                v.track.as_ref().map(|t| t.updates)
            );
        }
    }

    #[test]
    fn the_pure_modules_use_no_runtime_and_read_no_clock() {
        let sources = [
            ("engine.rs", include_str!("engine.rs")),
            ("deadline.rs", include_str!("deadline.rs")),
            ("tracker.rs", include_str!("tracker.rs")),
            ("sensor_status.rs", include_str!("sensor_status.rs")),
            ("integrity.rs", include_str!("integrity.rs")),
            ("admission.rs", include_str!("admission.rs")),
            ("auth.rs", include_str!("auth.rs")),
            ("api_access.rs", include_str!("api_access.rs")),
            ("ingest/frame.rs", include_str!("ingest/frame.rs")),
            ("publish/outbox.rs", include_str!("publish/outbox.rs")),
            (
                "publish/subscription.rs",
                include_str!("publish/subscription.rs"),
            ),
        ];
        let marker = ["#[cfg", "(test)]"].concat();
        for (name, text) in sources {
            let code = text.split(marker.as_str()).next().unwrap_or(text);
            for banned in ["tokio", "Instant::now", "SystemTime", "std::net", "std::fs"] {
                assert!(!code.contains(banned), "{name} uses {banned}");
            }
        }
    }

    #[test]
    fn snapshots_share_unchanged_vessels() {
        let (config, hits) = rhine();
        let mut engine = Engine::new(config);
        for h in &hits {
            engine.push(h, 0, i64::MAX);
        }
        let a = engine.snapshot(0);
        let b = engine.snapshot(1);
        assert!(Arc::ptr_eq(&a.vessels, &b.vessels));
    }

    #[test]
    fn silent_vessels_expire_and_leave_the_snapshot() {
        let (config, hits) = rhine();
        let expire_after = config.tracking.expire_after_ns;
        let mut engine = Engine::new(config);
        for h in &hits {
            engine.push(h, 0, i64::MAX);
        }
        engine.snapshot(0);
        assert!(engine.expire(expire_after, 0).is_empty());
        let gone = engine.expire(expire_after + 1, 0);
        assert_eq!(gone.len(), 3);
        assert!(engine.snapshot(expire_after + 1).vessels.is_empty());
    }
}
