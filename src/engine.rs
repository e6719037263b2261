//! The daemon's state machine (pure, synchronous, clock-free): the core's
//! [`Pipeline`] for grouping and solving, the [`Tracker`] over its fixes, sensor
//! status, and what each vessel last produced, with cheap snapshots of it all for
//! the REST API and new WebSocket clients.
//!
//! One engine thread owns an `Engine` (see `app`); nothing else mutates it, so
//! nothing here locks. Process time (`now_ns`) is an argument; data time is the
//! hits' own.

use std::sync::Arc;

use crate::config::Config;
use crate::deadline::Deadlines;
use crate::model::{EmitterId, FastMap, Hit};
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

/// How many of each emitter's completed windows an engine solves one of, with
/// `backlog_hits` queued for it in a queue of `capacity_hits`: every one until
/// the queue is fuller than `shed_from_share` of its capacity, then one in two,
/// then fewer, evenly over the rest of the queue, down to one in `max_one_in`
/// as it nears full (`shed_from_share` 1: every one, always).
///
/// The windows overlap (each hit is in its emitter's windows of the next two
/// rotations), so solving fewer of them loses no hit: it lets an engine that has
/// fallen behind catch up instead of dropping hits once its queue is full. It
/// starts only well into the queue, so that a passing backlog (a preempted
/// engine, a burst) costs no fixes (docs/performance.md, nineteenth session).
#[must_use]
pub fn solve_one_in(
    backlog_hits: usize,
    capacity_hits: usize,
    shed_from_share: f64,
    max_one_in: u32,
) -> u32 {
    let start_hits = (capacity_hits as f64 * shed_from_share.clamp(0.0, 1.0)) as usize;
    let max_one_in = max_one_in.max(1);
    if backlog_hits <= start_hits || start_hits >= capacity_hits {
        return 1;
    }
    let over = (backlog_hits - start_hits - 1) as u64;
    let span = (capacity_hits - start_hits) as u64;
    let level = 2 + over.saturating_mul(u64::from(max_one_in - 1)) / span;
    u32::try_from(level).unwrap_or(u32::MAX).min(max_one_in)
}

/// What one [`Engine::expire_step`] removed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expired {
    /// The vessels removed (their tombstones are to be sent).
    pub gone: Vec<EmitterId>,
    /// The budget ran out with more maybe due: take another step soon.
    pub more: bool,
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

/// Every vessel of a snapshot, by emitter id. A hash map: a snapshot round
/// writes every vessel that changed, twice (`SnapshotMaps::lag`), and a B-tree
/// of string keys spent most of the round comparing ids. Listings sort
/// ([`Snapshot::vessels_by_emitter`]).
pub type VesselMap = FastMap<EmitterId, Arc<VesselSnapshot>>;

/// The snapshot maps of [`Engine::snapshot_step`]: the published one, the spare
/// it replaced, and the round under way.
#[derive(Debug, Default)]
struct SnapshotMaps {
    published: Arc<VesselMap>,
    /// The map `published` replaced, to know it when it comes back.
    predecessor: std::sync::Weak<VesselMap>,
    /// That map was empty: a new empty map is as good a spare.
    predecessor_empty: bool,
    /// The snapshot with the predecessor map, back from the shell.
    spare: Option<Arc<Snapshot>>,
    /// Where the spare differs from `published`: the vessels the round that
    /// made `published` wrote. While a round is under way, those still to copy.
    lag: Vec<EmitterId>,
    /// The map the round under way writes.
    building: Option<VesselMap>,
    /// Vessels the round under way has still to write (rebuilt if they still
    /// exist, removed if not).
    round: Vec<EmitterId>,
    /// Vessels the round under way has written.
    written: Vec<EmitterId>,
    /// Rounds that found no spare and copied a published map with vessels.
    copies: u64,
}

impl SnapshotMaps {
    fn open_round(&mut self) {
        let spare = self
            .spare
            .take()
            .and_then(|s| Arc::try_unwrap(s).ok())
            .and_then(|s| Arc::try_unwrap(s.vessels).ok());
        self.building = Some(spare.unwrap_or_else(|| {
            if self.predecessor_empty {
                return VesselMap::default();
            }
            self.lag.clear();
            if !self.published.is_empty() {
                self.copies += 1;
            }
            VesselMap::clone(&self.published)
        }));
    }

    /// Publishes the map the round wrote; the vessels it wrote are where the
    /// map it replaces (the next spare) lags.
    fn close_round(&mut self) -> Option<Arc<VesselMap>> {
        let map = Arc::new(self.building.take()?);
        self.lag = std::mem::take(&mut self.written);
        let replaced = std::mem::replace(&mut self.published, Arc::clone(&map));
        self.predecessor = Arc::downgrade(&replaced);
        self.predecessor_empty = replaced.is_empty();
        self.spare = None;
        Some(map)
    }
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
    /// By emitter id (cheap to clone: the ids are shared), in no order.
    pub vessels: Arc<VesselMap>,
    pub sensors: Vec<SensorView>,
}

impl Snapshot {
    /// The vessels `keep` passes, in the order listings give them: by emitter
    /// id (only the kept ones are sorted).
    #[must_use]
    pub fn vessels_by_emitter(
        &self,
        keep: impl Fn(&VesselSnapshot) -> bool,
    ) -> Vec<&VesselSnapshot> {
        let mut vessels: Vec<&VesselSnapshot> = self
            .vessels
            .values()
            .map(AsRef::as_ref)
            .filter(|v| keep(v))
            .collect();
        vessels.sort_unstable_by(|a, b| a.emitter.cmp(&b.emitter));
        vessels
    }
}

/// One view of the snapshots of every engine shard: their vessels are disjoint
/// (each emitter belongs to one shard) and their sensor counts add up.
#[must_use]
pub fn merge(parts: &[Arc<Snapshot>]) -> Arc<Snapshot> {
    match parts {
        [] => Arc::default(),
        [one] => one.clone(),
        [first, rest @ ..] => {
            let mut vessels = VesselMap::clone(&first.vessels);
            vessels.reserve(rest.iter().map(|p| p.vessels.len()).sum());
            for part in rest {
                for (k, v) in part.vessels.iter() {
                    vessels.insert(k.clone(), v.clone());
                }
            }
            Arc::new(Snapshot {
                taken_at_ns: parts.iter().map(|p| p.taken_at_ns).min().unwrap_or(0),
                vessels: Arc::new(vessels),
                sensors: merge_sensors(parts.iter().map(|p| p.sensors.as_slice())),
            })
        }
    }
}

/// The sensor views of every shard as one (each shard counts the hits it got),
/// without the vessels: a merge of these costs the sensors, not the fleet.
#[must_use]
pub fn merge_sensors<'a>(mut parts: impl Iterator<Item = &'a [SensorView]>) -> Vec<SensorView> {
    let mut sensors = parts.next().map(<[SensorView]>::to_vec).unwrap_or_default();
    for part in parts {
        for (s, p) in sensors.iter_mut().zip(part) {
            s.hits_total += p.hits_total;
            s.rate_hz += p.rate_hz;
            s.online |= p.online;
            s.last_received_age_ns = match (s.last_received_age_ns, p.last_received_age_ns) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            s.last_hit_t_ns = s.last_hit_t_ns.max(p.last_hit_t_ns);
            s.health = s.health.worse(p.health);
        }
    }
    sensors
}

/// The pipeline, tracker and sensor status of one daemon.
#[derive(Debug)]
pub struct Engine {
    config: Arc<Config>,
    pipeline: Pipeline,
    tracker: Tracker,
    sensors: SensorStatus,
    /// Boxed, as the grouper's states are (`sweep::Grouper`).
    vessels: FastMap<EmitterId, Box<VesselState>>,
    /// When vessels without a track may expire.
    deadlines: Deadlines<EmitterId>,
    /// Vessels changed since the last snapshot (each listed once, by its flag).
    dirty: Vec<EmitterId>,
    /// Vessels removed since the last snapshot round began.
    removed: Vec<EmitterId>,
    /// Snapshot maps, double-buffered so that no round copies or frees a whole
    /// map ([`Engine::snapshot_step`]).
    maps: SnapshotMaps,
    newest_hit_ns: Option<i64>,
    /// One in how many of each emitter's windows are solved ([`solve_one_in`]).
    solve_one_in: u32,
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
            vessels: FastMap::default(),
            deadlines: Deadlines::default(),
            dirty: Vec::new(),
            removed: Vec::new(),
            maps: SnapshotMaps::default(),
            newest_hit_ns: None,
            solve_one_in: 1,
            core_expired_at_ns: None,
            config,
        }
    }

    #[must_use]
    pub fn config(&self) -> &Arc<Config> {
        &self.config
    }

    /// From the next hit on, solves one in `one_in` of each emitter's
    /// completed windows (1, the start: every one; see [`solve_one_in`]).
    pub fn set_solve_one_in(&mut self, one_in: u32) {
        self.solve_one_in = one_in.max(1);
    }

    /// One in how many of each emitter's windows are being solved.
    #[must_use]
    pub fn solving_one_in(&self) -> u32 {
        self.solve_one_in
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
        match self.pipeline.push_solving_one_in(hit, self.solve_one_in) {
            Err(rejection) => Step::Rejected(rejection),
            Ok(Output::Pending(pending)) => Step::Pending(pending),
            Ok(Output::Fix(fix)) => {
                let emitter = fix.emitter.clone();
                let track = self
                    .tracker
                    .update(&emitter, &Measurement::from_fix(&fix), now_ns);
                let v = self.touch(&emitter, now_ns);
                v.fixes += 1;
                v.last_fix = Some(Arc::new(fix));
                Step::Fix { emitter, track }
            }
            Ok(Output::NoFix(nofix)) => {
                let emitter = nofix.emitter.clone();
                let v = self.touch(&emitter, now_ns);
                v.nofixes += 1;
                v.last_nofix = Some(Arc::new(nofix));
                Step::NoFix { emitter }
            }
        }
    }

    /// The state of `emitter`, made (and queued to expire) if it is new, marked
    /// active at `now_ns` and changed for the next snapshot.
    fn touch(&mut self, emitter: &EmitterId, now_ns: i64) -> &mut VesselState {
        let due_ns = now_ns.saturating_add(self.config.tracking.expire_after_ns);
        let v = self
            .deadlines
            .entry(&mut self.vessels, emitter, due_ns, |queued_ns| {
                Box::new(VesselState {
                    queued_ns,
                    ..VesselState::default()
                })
            });
        v.last_activity_ns = now_ns;
        if !v.dirty {
            v.dirty = true;
            self.dirty.push(emitter.clone());
        }
        v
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
        self.expire_step(now_ns, wall_ns, usize::MAX).gone
    }

    /// [`Engine::expire`] removing at most `budget` vessels, so that a fleet
    /// falling silent at once is removed in steps between hits. The core's part
    /// is whole in every step (the recording replays it as one pass).
    pub fn expire_step(&mut self, now_ns: i64, wall_ns: i64, budget: usize) -> Expired {
        if let Some(newest) = self.newest_hit_ns {
            let cap = wall_ns.saturating_add(self.config.server.max_clock_ahead_ns);
            if self.pipeline.expire(newest.min(cap)) > 0 {
                self.core_expired_at_ns = Some(newest.min(cap));
            }
        }
        // A vessel whose track expired goes with it (its tombstone is sent);
        // one without a track goes when it has been silent as long.
        let mut gone = self.tracker.expire_some(now_ns, budget);
        for emitter in &gone {
            self.vessels.remove(emitter);
        }
        let limit = self.config.tracking.expire_after_ns;
        let tracker = &self.tracker;
        self.deadlines.expire(
            &mut self.vessels,
            now_ns,
            budget.saturating_sub(gone.len()),
            |v| &mut v.queued_ns,
            |emitter, v| {
                Some(match tracker.get(emitter) {
                    // Goes with its track; looked at again when the track may
                    // expire, so that a fleet that came at once is not popped
                    // at once for ever after.
                    Some(track) => track.updated_at_ns.saturating_add(limit).max(now_ns),
                    None => v.last_activity_ns.saturating_add(limit),
                })
            },
            |emitter, _| gone.push(emitter),
        );
        // The next snapshot round removes them from the map it writes.
        self.removed.extend(gone.iter().cloned());
        let more = self.tracker.expiry_due(now_ns) || self.deadlines.any_due(now_ns);
        Expired { gone, more }
    }

    /// The data time at which the last [`Engine::expire_step`] made the pipeline forget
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

    /// One step of building a snapshot: writes at most `budget` vessels and
    /// returns the snapshot once every vessel that had changed when the round
    /// began is written. Taking a snapshot in steps between hits keeps its cost
    /// from delaying the hits that arrive meanwhile.
    ///
    /// A round writes the spare map (the one the last snapshot replaced, handed
    /// back by [`Engine::recycle`]): first the vessels the last round changed,
    /// copied from the published map, which makes the two equal, then the
    /// vessels changed since. So a round costs what changed, never a copy of
    /// the whole map, and the replaced vessels are freed a few a step. Without
    /// a spare (a reader still held it, or the shell keeps none) the round
    /// copies the published map, in one step ([`Engine::snapshot_copies`]).
    pub fn snapshot_step(&mut self, now_ns: i64, budget: usize) -> Option<Snapshot> {
        let maps = &mut self.maps;
        if maps.building.is_none() {
            std::mem::swap(&mut maps.round, &mut self.dirty);
            maps.round.append(&mut self.removed);
            if maps.round.is_empty() {
                return Some(self.snapshot_of(Arc::clone(&self.maps.published), now_ns));
            }
            maps.open_round();
        }
        let building = maps.building.as_mut()?;
        let mut left = budget;
        while left > 0 {
            let Some(e) = maps.lag.pop() else {
                break;
            };
            left -= 1;
            match maps.published.get(&e) {
                Some(v) => building.insert(e, Arc::clone(v)),
                None => building.remove(&e),
            };
        }
        while left > 0 {
            let Some(e) = maps.round.pop() else {
                break;
            };
            left -= 1;
            match self.vessels.get_mut(&e) {
                Some(v) => {
                    v.dirty = false;
                    let snapshot = VesselSnapshot {
                        emitter: e.clone(),
                        last_fix: v.last_fix.clone(),
                        last_nofix: v.last_nofix.clone(),
                        fixes: v.fixes,
                        nofixes: v.nofixes,
                        track: self.tracker.get(&e).map(TrackSnapshot::of),
                    };
                    building.insert(e.clone(), Arc::new(snapshot));
                }
                // Removed since it changed.
                None => {
                    building.remove(&e);
                }
            }
            maps.written.push(e);
        }
        if !maps.lag.is_empty() || !maps.round.is_empty() {
            return None;
        }
        let map = maps.close_round()?;
        Some(self.snapshot_of(map, now_ns))
    }

    /// Snapshot rounds that had no spare map and copied the whole published one
    /// (it had vessels).
    #[must_use]
    pub fn snapshot_copies(&self) -> u64 {
        self.maps.copies
    }

    /// Hands back the snapshot a newer one replaced, whose map the next round
    /// writes (if nothing else holds it by then).
    pub fn recycle(&mut self, replaced: Arc<Snapshot>) {
        // Only the map the published one replaced is the spare its lag
        // describes (a round that changed nothing republishes the same map).
        if std::ptr::eq(
            Arc::as_ptr(&replaced.vessels),
            self.maps.predecessor.as_ptr(),
        ) {
            self.maps.spare = Some(replaced);
        }
    }

    fn snapshot_of(&self, vessels: Arc<VesselMap>, now_ns: i64) -> Snapshot {
        Snapshot {
            taken_at_ns: now_ns,
            vessels,
            sensors: self
                .sensors
                .views(now_ns)
                .map(|mut v| {
                    v.health = self.pipeline.integrity().health(v.sensor);
                    v
                })
                .collect(),
        }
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

    /// An engine fed the whole Rhine scenario (process time 0).
    fn fed_rhine() -> (Arc<Config>, Engine) {
        let (config, hits) = rhine();
        let mut engine = Engine::new(Arc::clone(&config));
        for h in &hits {
            engine.push(h, 0, i64::MAX);
        }
        (config, engine)
    }

    #[test]
    fn an_engine_behind_solves_fewer_windows_the_fuller_its_queue_up_to_the_limit() {
        // Shedding from half of a queue of 32,768: one in two past 16,384,
        // one in three past 21,846, one in four past 27,307.
        let one_in: Vec<u32> = [
            0,
            16_384,
            16_385,
            21_846,
            21_847,
            27_307,
            27_308,
            32_768,
            1 << 40,
        ]
        .iter()
        .map(|&backlog| solve_one_in(backlog, 32_768, 0.5, 4))
        .collect();
        assert_eq!(one_in, [1, 1, 2, 2, 3, 3, 4, 4, 4]);
        assert_eq!(solve_one_in(32_768, 32_768, 1.0, 4), 1, "1: never shed");
        assert_eq!(
            solve_one_in(32_768, 32_768, 0.5, 1),
            1,
            "one in one at most"
        );
        assert_eq!(solve_one_in(1, 32_768, 0.0, 64), 2, "from the first hit");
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
    fn a_snapshot_lists_its_vessels_by_emitter_id() {
        // Enough vessels that the map's own order is not sorted by chance.
        let ids: Vec<String> = (0..64).rev().map(|i| format!("E-{i:03}")).collect();
        let vessels: VesselMap = ids
            .iter()
            .map(|id| {
                let emitter = EmitterId::new(id);
                let v = VesselSnapshot {
                    emitter: emitter.clone(),
                    last_fix: None,
                    last_nofix: None,
                    fixes: 0,
                    nofixes: 0,
                    track: None,
                };
                (emitter, Arc::new(v))
            })
            .collect();
        let snap = Snapshot {
            taken_at_ns: 0,
            vessels: Arc::new(vessels),
            sensors: Vec::new(),
        };
        let listed: Vec<&str> = snap
            .vessels_by_emitter(|_| true)
            .iter()
            .map(|v| v.emitter.as_str())
            .collect();
        let mut expected: Vec<&str> = ids.iter().map(String::as_str).collect();
        expected.sort_unstable();
        assert_eq!(listed, expected);
        // A filter keeps its vessels in the same order.
        let odd: Vec<&str> = snap
            .vessels_by_emitter(|v| v.emitter.as_str().ends_with(['1', '3', '5', '7', '9']))
            .iter()
            .map(|v| v.emitter.as_str())
            .collect();
        let expected_odd: Vec<&str> = expected
            .iter()
            .copied()
            .filter(|e| e.ends_with(['1', '3', '5', '7', '9']))
            .collect();
        assert_eq!(odd.len(), 32);
        assert_eq!(odd, expected_odd);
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

    /// What a snapshot says of each vessel, to compare two.
    fn summary(s: &Snapshot) -> Vec<(EmitterId, u64, u64, Option<u64>)> {
        s.vessels_by_emitter(|_| true)
            .into_iter()
            .map(|v| {
                (
                    v.emitter.clone(),
                    v.fixes,
                    v.nofixes,
                    v.track.as_ref().map(|t| t.updates),
                )
            })
            .collect()
    }

    #[test]
    fn rounds_that_write_the_recycled_map_equal_fresh_snapshots_and_copy_nothing() {
        let (config, hits) = rhine();
        let expire_after = config.tracking.expire_after_ns;
        let mut recycling = Engine::new(Arc::clone(&config));
        let mut fresh = Engine::new(config);
        // The shell's watch channel: it holds the latest snapshot only.
        let mut held: Arc<Snapshot> = Arc::default();
        let mut rounds = 0;
        for (i, h) in hits.iter().enumerate() {
            recycling.push(h, 0, i64::MAX);
            fresh.push(h, 0, i64::MAX);
            if let Some(s) = recycling.snapshot_step(0, 2) {
                rounds += 1;
                let replaced = std::mem::replace(&mut held, Arc::new(s));
                recycling.recycle(replaced);
                if i % 7 == 0 {
                    let _ = fresh.snapshot_step(0, usize::MAX);
                    while recycling.maps.building.is_some() || !recycling.dirty.is_empty() {
                        if let Some(s) = recycling.snapshot_step(0, 2) {
                            let replaced = std::mem::replace(&mut held, Arc::new(s));
                            recycling.recycle(replaced);
                        }
                    }
                    assert_eq!(summary(&held), summary(&fresh.snapshot(0)), "at hit {i}");
                }
            }
        }
        // Removals reach both maps of the pair.
        for engine in [&mut recycling, &mut fresh] {
            assert_eq!(engine.expire(expire_after + 1, 0).len(), 3);
        }
        for _ in 0..3 {
            let s = recycling.snapshot(expire_after + 1);
            let replaced = std::mem::replace(&mut held, Arc::new(s));
            recycling.recycle(replaced);
        }
        assert!(held.vessels.is_empty());
        assert!(fresh.snapshot(expire_after + 1).vessels.is_empty());
        assert!(rounds > 100, "{rounds} rounds");
        assert_eq!(recycling.snapshot_copies(), 0);
    }

    #[test]
    fn a_snapshot_still_read_elsewhere_is_copied_not_written() {
        let (config, hits) = rhine();
        let mut engine = Engine::new(config);
        let (first, second) = hits.split_at(hits.len() / 2);
        for h in first {
            engine.push(h, 0, i64::MAX);
        }
        let a = Arc::new(engine.snapshot(0));
        let before = summary(&a);
        for h in &second[..second.len() / 2] {
            engine.push(h, 0, i64::MAX);
        }
        let b = Arc::new(engine.snapshot(0));
        // `a` is handed back while a reader still holds it.
        let reader = Arc::clone(&a);
        engine.recycle(a);
        for h in &second[second.len() / 2..] {
            engine.push(h, 0, i64::MAX);
        }
        let copies = engine.snapshot_copies();
        let c = engine.snapshot(0);
        assert_eq!(engine.snapshot_copies(), copies + 1);
        assert_eq!(
            summary(&reader),
            before,
            "what the reader holds is unchanged"
        );
        assert_ne!(summary(&b), summary(&c));
    }

    #[test]
    fn snapshots_share_unchanged_vessels() {
        let (_, mut engine) = fed_rhine();
        let a = engine.snapshot(0);
        let b = engine.snapshot(1);
        assert!(Arc::ptr_eq(&a.vessels, &b.vessels));
    }

    #[test]
    fn silent_vessels_expire_and_leave_the_snapshot() {
        let (config, mut engine) = fed_rhine();
        let expire_after = config.tracking.expire_after_ns;
        engine.snapshot(0);
        assert!(engine.expire(expire_after, 0).is_empty());
        let gone = engine.expire(expire_after + 1, 0);
        assert_eq!(gone.len(), 3);
        assert!(engine.snapshot(expire_after + 1).vessels.is_empty());
    }

    #[test]
    fn a_fleet_falling_silent_at_once_is_removed_in_steps_of_the_budget() {
        let (config, mut engine) = fed_rhine();
        let expire_after = config.tracking.expire_after_ns;
        let now_ns = expire_after + 1;
        let mut steps = Vec::new();
        loop {
            let step = engine.expire_step(now_ns, 0, 2);
            assert!(step.gone.len() <= 2);
            let more = step.more;
            steps.push(step.gone.len());
            if !more {
                break;
            }
        }
        assert_eq!(steps.iter().sum::<usize>(), 3, "{steps:?}");
        assert!(steps.len() >= 2, "{steps:?}");
        assert_eq!(engine.active_vessels(), 0);
        assert!(engine.snapshot(now_ns).vessels.is_empty());
        assert_eq!(engine.expire_step(now_ns, 0, 2), Expired::default());
    }
}
