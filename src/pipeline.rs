//! The positioning core as one pure state machine: hits in, fixes and explained
//! no-fixes out. `beamfix locate` drives it from a file, the daemon from sockets;
//! both call exactly this code.

use std::sync::Arc;

use nalgebra::Vector2;

use crate::config::{Config, Method};
use crate::deadline::Deadlines;
use crate::integrity::IntegrityMonitor;
use crate::model::{first_sighting, EmitterId, FastMap, Hit, SensorIndex, NS_PER_S};
use crate::solver::{self, Hint, Observation, RatePrior, Solution, SolveError, Window};
use crate::sweep::{Grouped, Grouper, Pending, Rejection, StoredHit};

/// A published position.
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    pub emitter: EmitterId,
    /// The instant the position refers to, ns since the Unix epoch.
    pub t_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub utm_zone: Arc<str>,
    pub easting_m: f64,
    pub northing_m: f64,
    pub solution: Solution,
    /// Distinct sensors whose hits the fix used, in time order of first use.
    pub sensors: Vec<SensorIndex>,
    /// Hits the integrity test excluded.
    pub excluded: Vec<StoredHit>,
    /// Hits the fix used.
    pub hits_used: usize,
    /// Sensors the integrity monitor ([`crate::integrity`]) had excluded, whose
    /// hits in the window (listed in `excluded` too) the fix left out.
    pub excluded_sensors: Vec<SensorIndex>,
}

/// A window that gave no position, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct NoFix {
    pub emitter: EmitterId,
    pub t_ns: i64,
    pub error: SolveError,
    pub sensors: Vec<SensorIndex>,
}

/// What one hit led to.
// A fix is the common case and is handed straight on; boxing it would add an
// allocation per hit to save a copy.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Fix(Fix),
    NoFix(NoFix),
    /// Accepted; no window completed (and why).
    Pending(Pending),
}

/// The previous fix of an emitter, the next window's starting point.
#[derive(Debug, Clone, Copy)]
struct LastFix {
    t_ns: i64,
    position_m: Vector2<f64>,
    velocity_mps: Vector2<f64>,
    turn_rate_rad_s: f64,
    period_s: f64,
}

/// Memory of an antenna's rotation rate relative to the hull: a fading-memory,
/// inverse-variance mean of the per-window samples the solver reports. The beam
/// rate minus this is the vessel's rate of turn, which bends its track.
#[derive(Debug, Clone, Copy, Default)]
struct AntennaRate {
    information: f64,
    weighted_sum: f64,
    t_ns: i64,
    windows: u32,
}

/// A memory this sure (rad/s, 1-sigma) needs fresh samples only now and then: its
/// error bends a 5 m/s track by under 2 cm over a window.
const ANTENNA_SETTLED_RAD_S: f64 = 3e-3;
/// While unsettled, every this many windows of an emitter give a sample (a
/// moving vessel's costs an extra fit); once settled, sixteen times fewer.
const ANTENNA_SAMPLE_EVERY: u32 = 4;

/// Time constant of the antenna-rate memory, seconds.
const ANTENNA_MEMORY_S: f64 = 600.0;
/// Rate wander (rad/s, 1-sigma) no amount of averaging removes.
const ANTENNA_RATE_FLOOR_RAD_S: f64 = 1e-4;
/// A beam period this far (relative) from the remembered antenna's means the
/// radar changed speed: the memory is dropped.
const ANTENNA_RESET_SHARE: f64 = 0.05;

impl AntennaRate {
    fn decay(&mut self, t_ns: i64) {
        let dt_s = (t_ns - self.t_ns).max(0) as f64 / NS_PER_S;
        let f = (-dt_s / ANTENNA_MEMORY_S).exp();
        self.information *= f;
        self.weighted_sum *= f;
        self.t_ns = self.t_ns.max(t_ns);
    }

    fn add(&mut self, t_ns: i64, rate_rad_s: f64, var: f64) {
        if !(var > 0.0 && rate_rad_s.is_finite()) {
            return;
        }
        self.decay(t_ns);
        self.information += 1.0 / var;
        self.weighted_sum += rate_rad_s / var;
    }

    /// Whether this window should contribute a sample.
    fn want_sample(&mut self) -> bool {
        self.windows = self.windows.wrapping_add(1);
        let settled = self
            .prior()
            .is_some_and(|p| p.sigma_rad_s <= ANTENNA_SETTLED_RAD_S);
        let every = if settled {
            16 * ANTENNA_SAMPLE_EVERY
        } else {
            ANTENNA_SAMPLE_EVERY
        };
        self.information == 0.0 || self.windows.is_multiple_of(every)
    }

    fn prior(&self) -> Option<RatePrior> {
        (self.information > 0.0).then(|| RatePrior {
            rate_rad_s: self.weighted_sum / self.information,
            sigma_rad_s: (1.0 / self.information + ANTENNA_RATE_FLOOR_RAD_S.powi(2)).sqrt(),
        })
    }
}

/// What the pipeline remembers of an emitter between its windows (one map, so
/// one hash of the id per window).
#[derive(Debug, Clone, Copy, Default)]
struct EmitterMemory {
    last_fix: Option<LastFix>,
    antenna: AntennaRate,
    /// Windows left unsolved since the last solved one
    /// ([`Pipeline::push_solving_one_in`]).
    windows_shed: u32,
    /// The instant this memory is queued at in `Pipeline::memory_deadlines`.
    queued_ns: i64,
}

impl EmitterMemory {
    /// Data time after which nothing here is of use: neither the fix nor the
    /// antenna's samples (a never-sampled antenna's `t_ns` is 0) is younger than
    /// twice the emitter timeout. It may move earlier when a late window's fix
    /// replaces a newer one; the memory then goes a little late. When a memory
    /// goes can still change later fixes (a kept one keeps its count of
    /// windows towards the next antenna sample), so memories go only in the
    /// passes the recording replays ([`Pipeline::expire`]).
    fn expires_at_ns(&self, stale_ns: i64) -> i64 {
        let fix_ns = self.last_fix.map_or(i64::MIN, |f| f.t_ns);
        fix_ns.max(self.antenna.t_ns).saturating_add(stale_ns)
    }
}

/// Age (data time) beyond which an emitter's remembered fix and antenna rate
/// are not used: twice the emitter timeout.
fn memory_stale_ns(config: &Config) -> i64 {
    config.grouping.emitter_timeout_ns.saturating_mul(2)
}

/// Grouping plus solving, per emitter.
#[derive(Debug)]
pub struct Pipeline {
    config: Config,
    method: Method,
    grouper: Grouper,
    /// Boxed, as the grouper's states are (`sweep::Grouper`).
    memory: FastMap<EmitterId, Box<EmitterMemory>>,
    memory_deadlines: Deadlines<EmitterId>,
    utm_zone: Arc<str>,
    obs: Vec<Observation>,
    scratch: Vec<Observation>,
    integrity: IntegrityMonitor,
    /// The window's hits without those of excluded sensors, and those left out.
    kept: Vec<StoredHit>,
    left_out: Vec<StoredHit>,
    probe_obs: Vec<Observation>,
}

impl Pipeline {
    /// A pipeline for `config`, solving with `method` (normally `config.solver.method`).
    #[must_use]
    pub fn new(config: Config, method: Method) -> Self {
        let centre_lat = config
            .network
            .to_geodetic(Vector2::zeros())
            .map_or(f64::NAN, |(lat, _)| lat);
        let utm_zone = Arc::from(config.network.frame.zone_label(centre_lat));
        let n_sensors = config.network.len();
        Self {
            grouper: Grouper::new(config.grouping.clone(), config.radar.clone())
                .with_limits(crate::sweep::EmitterLimits::of(&config.limits)),
            method,
            config,
            memory: FastMap::default(),
            memory_deadlines: Deadlines::default(),
            utm_zone,
            obs: Vec::new(),
            scratch: Vec::new(),
            integrity: IntegrityMonitor::new(n_sensors),
            probe_obs: Vec::new(),
            kept: Vec::new(),
            left_out: Vec::new(),
        }
    }

    #[must_use]
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The observations of the most recently solved window (times relative to its
    /// fix's `t_ns`), for diagnostics and for the bound of that window.
    #[must_use]
    pub fn last_window(&self) -> &[Observation] {
        &self.obs
    }

    /// Emitters currently tracked by the grouping stage.
    #[must_use]
    pub fn emitters(&self) -> usize {
        self.grouper.emitters()
    }

    /// Emitters the grouping stage evicted to respect `limits.max_emitters`.
    #[must_use]
    pub fn evicted_emitters(&self) -> u64 {
        self.grouper.evicted()
    }

    /// Forgets emitters silent since `now_ns - emitter_timeout`; returns how many.
    ///
    /// Memories of fixes and antennas older than twice the timeout go in the same
    /// pass, and only in a pass that forgot emitters: the recording keeps exactly
    /// those passes for replay, so a replay forgets the same memories at the same
    /// hits.
    pub fn expire(&mut self, now_ns: i64) -> usize {
        let n = self.grouper.expire(now_ns);
        if n > 0 {
            let stale_ns = memory_stale_ns(&self.config);
            self.memory_deadlines.expire(
                &mut self.memory,
                now_ns,
                usize::MAX,
                |m| &mut m.queued_ns,
                |_, m| Some(m.expires_at_ns(stale_ns)),
                |_, _| {},
            );
        }
        n
    }

    /// Feeds one hit; every window it completes is solved.
    pub fn push(&mut self, hit: &Hit) -> Result<Output, Rejection> {
        self.push_solving_one_in(hit, 1)
    }

    /// Feeds one hit, solving only one in `one_in` of its emitter's completed
    /// windows (1: every one): what an engine that has fallen behind does
    /// ([`crate::engine::solve_one_in`]) rather than let its queue overflow and
    /// drop hits. A window left unsolved gives [`Pending::Shed`]; its hits stay
    /// in the emitter's next windows, which the solved one sees. An emitter
    /// without a fresh fix to start from has every window solved. Given the same hits
    /// and the same `one_in` for each, the same windows are solved (replay).
    pub fn push_solving_one_in(&mut self, hit: &Hit, one_in: u32) -> Result<Output, Rejection> {
        let view = match self.grouper.push(hit)? {
            Grouped::Pending(p) => return Ok(Output::Pending(p)),
            Grouped::Window(view) => view,
        };
        let net = &self.config.network;
        let all_hits = view.hits;
        // Hits of sensors the integrity monitor excluded are left out.
        let (hits, sweep_start) = if self.integrity.any_excluded() {
            split_excluded(
                &self.integrity,
                all_hits,
                view.sweep_start,
                &mut self.kept,
                &mut self.left_out,
            )
        } else {
            self.left_out.clear();
            (all_hits, view.sweep_start)
        };
        let reference = match self.method {
            Method::Wls => hits,
            Method::Paper | Method::PaperPrinted => &hits[sweep_start..],
        };
        let t_ref_ns = mean_ns(reference);
        // What is older than twice the emitter timeout is not used, whether or
        // not an expiry pass has removed it yet.
        let stale_ns = memory_stale_ns(&self.config);
        let memory = self.memory_deadlines.entry(
            &mut self.memory,
            &view.emitter,
            t_ref_ns.saturating_add(stale_ns),
            |queued_ns| {
                Box::new(EmitterMemory {
                    queued_ns,
                    ..EmitterMemory::default()
                })
            },
        );
        // Shed only behind a fix the solved windows start from (a fresh one).
        let fresh_fix = memory
            .last_fix
            .is_some_and(|f| t_ref_ns.saturating_sub(f.t_ns) <= stale_ns);
        if fresh_fix && memory.windows_shed.saturating_add(1) < one_in {
            memory.windows_shed += 1;
            return Ok(Output::Pending(Pending::Shed));
        }
        memory.windows_shed = 0;
        self.obs.clear();
        self.obs.extend(hits.iter().map(|h| Observation {
            sensor: h.sensor,
            pos_m: net.position(h.sensor),
            t_s: (h.t_ns - t_ref_ns) as f64 / NS_PER_S,
            sigma_s: net.timing_sigma_s[h.sensor.get()],
        }));
        if memory.antenna.information > 0.0
            && t_ref_ns.saturating_sub(memory.antenna.t_ns) > stale_ns
        {
            memory.antenna = AntennaRate::default();
        }
        let hint = memory.last_fix.and_then(|f| {
            let dt_s = (t_ref_ns - f.t_ns) as f64 / NS_PER_S;
            let fresh = t_ref_ns.saturating_sub(f.t_ns) <= stale_ns;
            (fresh && dt_s.abs() < 3.0 * view.period_s).then(|| Hint {
                position_m: f.position_m + f.velocity_mps * dt_s,
                velocity_mps: f.velocity_mps,
                turn_rate_rad_s: f.turn_rate_rad_s,
                period_s: Some(f.period_s),
            })
        });
        let antenna = &mut memory.antenna;
        let mut antenna_rate = antenna.prior();
        if let Some(p) = self.config.radar.known_period_s {
            // A configured period is the antenna's; only a turn changes the beam's.
            antenna_rate = Some(RatePrior {
                rate_rad_s: std::f64::consts::TAU / p,
                sigma_rad_s: ANTENNA_RATE_FLOOR_RAD_S,
            });
        } else if let Some(prior) = antenna_rate {
            let beam_rate = std::f64::consts::TAU / view.period_s;
            if (beam_rate - prior.rate_rad_s).abs() > ANTENNA_RESET_SHARE * prior.rate_rad_s {
                *antenna = AntennaRate::default();
                antenna_rate = None;
            }
        }
        let want_antenna_sample =
            self.config.radar.known_period_s.is_none() && antenna.want_sample();
        let window = Window {
            obs: &self.obs,
            sweep_start,
            period_s: view.period_s,
            period_known: view.period_known,
            hint,
            antenna_rate,
            want_antenna_sample,
        };
        let emitter = view.emitter;
        let result = solver::solve(
            &window,
            self.method,
            self.config.radar.rotation,
            &self.config.solver,
            &mut self.scratch,
        );
        let pushed = StoredHit {
            sensor: hit.sensor,
            t_ns: hit.t_ns,
        };
        if let Ok(solution) = &result {
            judge(&mut self.integrity, hits, solution, pushed, t_ref_ns);
        }
        if self.left_out.contains(&pushed) {
            let probe = Probe {
                net,
                method: self.method,
                rotation: self.config.radar.rotation,
                cfg: &self.config.solver,
            };
            probe.run(
                &mut self.integrity,
                pushed,
                all_hits,
                view.sweep_start,
                &window,
                t_ref_ns,
                &mut self.probe_obs,
                &mut self.scratch,
            );
        }
        let sensors_of = |used: &dyn Fn(usize) -> bool| {
            let mut s: Vec<SensorIndex> = Vec::with_capacity(hits.len());
            let mut seen = 0_u64;
            for (i, h) in hits.iter().enumerate() {
                if used(i) && first_sighting(&mut seen, h.sensor, || s.contains(&h.sensor)) {
                    s.push(h.sensor);
                }
            }
            s
        };
        match result {
            Ok(solution) => {
                let (lat_deg, lon_deg) = net
                    .to_geodetic(solution.position_m)
                    .map_err(|_| ())
                    .unwrap_or((f64::NAN, f64::NAN));
                if !lat_deg.is_finite() {
                    // A position outside the frame's domain is no position.
                    return Ok(Output::NoFix(NoFix {
                        emitter,
                        t_ns: t_ref_ns,
                        error: SolveError::DegenerateGeometry { hdop: f64::MAX },
                        sensors: sensors_of(&|_| true),
                    }));
                }
                let utm = net.to_utm(solution.position_m);
                if let Some((rate, var)) = solution.antenna_rate_sample {
                    memory.antenna.add(t_ref_ns, rate, var);
                }
                memory.last_fix = Some(LastFix {
                    t_ns: t_ref_ns,
                    position_m: solution.position_m,
                    velocity_mps: solution.velocity.map_or(Vector2::zeros(), |(v, _)| v),
                    turn_rate_rad_s: solution.turn_rate_rad_s.unwrap_or(0.0),
                    period_s: solution.period_s,
                });
                let sensors = sensors_of(&|i| solution.uses(i));
                let mut excluded: Vec<StoredHit> =
                    solution.excluded.iter().map(|&i| hits[i]).collect();
                excluded.extend_from_slice(&self.left_out);
                let mut excluded_sensors: Vec<SensorIndex> = Vec::new();
                for h in &self.left_out {
                    if !excluded_sensors.contains(&h.sensor) {
                        excluded_sensors.push(h.sensor);
                    }
                }
                let hits_used = (0..hits.len()).filter(|&i| solution.uses(i)).count();
                Ok(Output::Fix(Fix {
                    emitter,
                    t_ns: t_ref_ns,
                    lat_deg,
                    lon_deg,
                    utm_zone: self.utm_zone.clone(),
                    easting_m: utm.x,
                    northing_m: utm.y,
                    solution,
                    sensors,
                    excluded,
                    hits_used,
                    excluded_sensors,
                }))
            }
            Err(error) => Ok(Output::NoFix(NoFix {
                emitter,
                t_ns: t_ref_ns,
                error,
                sensors: sensors_of(&|_| true),
            })),
        }
    }
}

impl Pipeline {
    /// The integrity monitor's view of every sensor (see [`crate::integrity`]).
    #[must_use]
    pub fn integrity(&self) -> &IntegrityMonitor {
        &self.integrity
    }
}

/// Splits a window's hits into those of sensors in use (`kept`) and those of
/// excluded sensors (`left_out`); returns the kept hits and where their newest
/// rotation starts.
// Taken rarely: out of line, so that the common path's code stays small
// (the instruction cache; docs/performance.md, eighteenth session).
#[cold]
fn split_excluded<'a>(
    integrity: &IntegrityMonitor,
    hits: &[StoredHit],
    sweep_start: usize,
    kept: &'a mut Vec<StoredHit>,
    left_out: &mut Vec<StoredHit>,
) -> (&'a [StoredHit], usize) {
    kept.clear();
    left_out.clear();
    let mut kept_sweep_start = 0;
    for (i, h) in hits.iter().enumerate() {
        if integrity.is_excluded(h.sensor) {
            left_out.push(*h);
        } else {
            if i < sweep_start {
                kept_sweep_start += 1;
            }
            kept.push(*h);
        }
    }
    (kept.as_slice(), kept_sweep_start)
}

/// Feeds the solved window's verdict on the hit that completed it to the monitor:
/// bad when the integrity test excluded it. Each hit is judged once, in the window
/// it completed, so one stray hit is one bad sample, however many later windows
/// hold it.
fn judge(
    integrity: &mut IntegrityMonitor,
    hits: &[StoredHit],
    solution: &Solution,
    pushed: StoredHit,
    t_ns: i64,
) {
    if let Some(j) = hits.iter().rposition(|h| *h == pushed) {
        integrity.observe(pushed.sensor, solution.excluded.contains(&j), t_ns);
    }
}

/// What a probe solve needs of the pipeline.
struct Probe<'a> {
    net: &'a crate::config::Network,
    method: Method,
    rotation: crate::config::Rotation,
    cfg: &'a crate::config::SolverConfig,
}

impl Probe<'_> {
    /// Solves the window again with the hits of its excluded sensors, when the hit
    /// that completed it is one of theirs, and feeds the verdict on that hit to the
    /// monitor. The probe's solution is evidence only; it is never published.
    #[allow(clippy::too_many_arguments)]
    // Taken rarely: out of line, so that the common path's code stays small
    // (the instruction cache; docs/performance.md, eighteenth session).
    #[cold]
    fn run(
        &self,
        integrity: &mut IntegrityMonitor,
        pushed: StoredHit,
        all_hits: &[StoredHit],
        sweep_start: usize,
        window: &Window<'_>,
        t_ref_ns: i64,
        obs: &mut Vec<Observation>,
        scratch: &mut Vec<Observation>,
    ) {
        obs.clear();
        obs.extend(all_hits.iter().map(|h| Observation {
            sensor: h.sensor,
            pos_m: self.net.position(h.sensor),
            t_s: (h.t_ns - t_ref_ns) as f64 / NS_PER_S,
            sigma_s: self.net.timing_sigma_s[h.sensor.get()],
        }));
        let full = Window {
            obs,
            sweep_start,
            want_antenna_sample: false,
            ..*window
        };
        if let Ok(solution) = solver::solve(&full, self.method, self.rotation, self.cfg, scratch) {
            judge(integrity, all_hits, &solution, pushed, t_ref_ns);
        }
    }
}

/// Mean instant of hits, exact in integer nanoseconds (no float rounding of epoch
/// times).
fn mean_ns(hits: &[StoredHit]) -> i64 {
    let Some(first) = hits.first() else {
        return 0;
    };
    let n = hits.len() as i64;
    let sum: i64 = hits.iter().map(|h| h.t_ns - first.t_ns).sum();
    first.t_ns + sum.div_euclid(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Rotation;
    use crate::sim::Scenario;

    /// Runs the embedded Rhine scenario for `duration_s` after `edit`, keeping the
    /// hits `keep` accepts; returns the fixes with their errors against the truth
    /// (metres).
    fn run_filtered(
        duration_s: f64,
        edit: impl FnOnce(&mut Scenario),
        keep: impl Fn(&Hit) -> bool,
    ) -> (Vec<Fix>, Vec<f64>) {
        let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        sc.simulation.duration_s = duration_s;
        sc.simulation.spurious_rate_hz = 0.0;
        edit(&mut sc);
        let mut p = Pipeline::new(sc.config.clone(), Method::Wls);
        let mut fixes = Vec::new();
        let mut errors = Vec::new();
        for h in sc.run().hits.iter().filter(|h| keep(h)) {
            if let Ok(Output::Fix(f)) = p.push(h) {
                let v = sc
                    .vessels
                    .iter()
                    .find(|v| v.emitter == f.emitter)
                    .expect("vessel");
                let truth = v.state_at(sc.simulation.start_ns, f.t_ns);
                errors.push((f.solution.position_m - truth.position_m).norm());
                fixes.push(f);
            }
        }
        (fixes, errors)
    }

    fn run(duration_s: f64, edit: impl FnOnce(&mut Scenario)) -> (Vec<Fix>, Vec<f64>) {
        run_filtered(duration_s, edit, |_| true)
    }

    fn rms(e: &[f64]) -> f64 {
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    }

    #[test]
    fn shedding_solves_one_in_n_of_each_emitters_windows_and_keeps_the_accuracy() {
        let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        sc.simulation.duration_s = 120.0;
        let hits = sc.run().hits;
        let error_m = |f: &Fix| {
            let v = sc.vessels.iter().find(|v| v.emitter == f.emitter);
            let truth = v.expect("vessel").state_at(sc.simulation.start_ns, f.t_ns);
            (f.solution.position_m - truth.position_m).norm()
        };
        let (mut every, mut shed) = (
            Pipeline::new(sc.config.clone(), Method::Wls),
            Pipeline::new(sc.config.clone(), Method::Wls),
        );
        let (mut every_errors, mut shed_errors) = (Vec::new(), Vec::new());
        // Per emitter, the outcomes of its windows: 'F' a fix, 'N' no fix,
        // '-' shed.
        let mut outcomes: std::collections::BTreeMap<EmitterId, String> = Default::default();
        for h in &hits {
            let windows_before = outcomes.values().map(String::len).sum::<usize>();
            match shed.push_solving_one_in(h, 3) {
                Ok(Output::Fix(f)) => {
                    shed_errors.push(error_m(&f));
                    outcomes.entry(f.emitter).or_default().push('F');
                }
                Ok(Output::NoFix(n)) => outcomes.entry(n.emitter).or_default().push('N'),
                Ok(Output::Pending(Pending::Shed)) => {
                    outcomes.entry(h.emitter.clone()).or_default().push('-');
                }
                _ => {}
            }
            // The same hits complete the same windows, solved or not.
            let completed = outcomes.values().map(String::len).sum::<usize>() > windows_before;
            match every.push(h) {
                Ok(Output::Fix(f)) => {
                    every_errors.push(error_m(&f));
                    assert!(completed);
                }
                Ok(Output::NoFix(_)) => assert!(completed),
                _ => assert!(!completed),
            }
        }
        assert_eq!(outcomes.len(), sc.vessels.len());
        for (emitter, o) in &outcomes {
            // From its first fix on, two windows shed before each solved one.
            let after_first = &o[o.find('F').expect("a fix")..];
            let runs: Vec<usize> = after_first
                .split(['F', 'N'])
                .skip(1)
                .map(str::len)
                .collect();
            let (last, between) = runs.split_last().expect("windows");
            assert!(between.iter().all(|&n| n == 2), "{emitter}: {o}");
            assert!(*last <= 2, "{emitter}: {o}");
        }
        // The figures of docs/performance.md, nineteenth session (`cargo test
        // --release --lib -- shedding_solves_one_in_n --nocapture`).
        eprintln!(
            "one window in 3: {} fixes, RMS {:.3} m; every window: {} fixes, RMS {:.3} m",
            shed_errors.len(),
            rms(&shed_errors),
            every_errors.len(),
            rms(&every_errors)
        );
        assert!(shed_errors.len() * 3 <= every_errors.len() + 3 * outcomes.len());
        assert!(shed_errors.len() * 3 + 9 >= every_errors.len());
        assert!(
            rms(&shed_errors) < 1.2 * rms(&every_errors),
            "shed {} every {}",
            rms(&shed_errors),
            rms(&every_errors)
        );
    }

    #[test]
    fn an_emitter_back_after_a_long_silence_has_its_first_windows_solved_while_shedding() {
        let mut sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        sc.simulation.duration_s = 60.0;
        let hits = sc.run().hits;
        let gap_ns = 3 * sc.config.grouping.emitter_timeout_ns;
        let mut p = Pipeline::new(sc.config.clone(), Method::Wls);
        for h in &hits {
            let _ = p.push_solving_one_in(h, 4);
        }
        // The same traffic again after three emitter timeouts: each vessel's
        // fix from before is stale, so its first windows are all solved.
        let mut first_after: std::collections::BTreeMap<EmitterId, bool> = Default::default();
        for h in &hits {
            let later = Hit {
                t_ns: h.t_ns + gap_ns,
                ..h.clone()
            };
            let solved = match p.push_solving_one_in(&later, 4) {
                Ok(Output::Fix(_) | Output::NoFix(_)) => true,
                Ok(Output::Pending(Pending::Shed)) => false,
                _ => continue,
            };
            first_after.entry(h.emitter.clone()).or_insert(solved);
        }
        assert_eq!(first_after.len(), sc.vessels.len());
        assert!(first_after.values().all(|&s| s), "{first_after:?}");
    }

    #[test]
    fn a_counterclockwise_radar_is_located_as_well_as_a_clockwise_one() {
        let (_, cw) = run(120.0, |_| {});
        let (fixes, ccw) = run(120.0, |sc| {
            sc.config.radar.rotation = Rotation::Counterclockwise
        });
        assert!(fixes.len() > 300);
        assert!(
            rms(&ccw) < 1.5 * rms(&cw),
            "cw {} ccw {}",
            rms(&cw),
            rms(&ccw)
        );
        assert!(rms(&ccw) < 0.5, "{}", rms(&ccw));
    }

    #[test]
    fn a_sensor_with_a_one_millisecond_clock_offset_is_excluded_within_a_few_rotations() {
        let r3 = SensorIndex(2);
        let (without_fixes, without) = run_filtered(300.0, |_| {}, |h| h.sensor != r3);
        let (fixes, errors) = run(300.0, |sc| {
            sc.simulation.clock_offsets_s[r3.get()] = 1e-3;
        });
        let first = fixes
            .iter()
            .position(|f| f.excluded_sensors.contains(&r3))
            .expect("R3 excluded");
        // Latency from the first fix whose window held an R3 hit, in rotations of
        // the slowest radar of the scenario (2.5 s).
        let seen = fixes
            .iter()
            .find(|f| f.sensors.contains(&r3) || f.excluded.iter().any(|h| h.sensor == r3))
            .map_or(i64::MAX, |f| f.t_ns);
        let rotations = (fixes[first].t_ns - seen) as f64 / 1e9 / 2.5;
        eprintln!("R3 excluded {rotations:.1} rotations after its first hit in a fix");
        assert!(rotations < 4.0, "{rotations}");
        // Once out it stays out: every later fix leaves it out.
        let later = &fixes[first..];
        assert!(later.iter().all(
            |f| !f.sensors.contains(&r3) && f.excluded_sensors.contains(&r3)
                || !f.excluded.iter().any(|h| h.sensor == r3)
        ));
        // Accuracy from two rotations after the exclusion on, once the windows that
        // held R3 hits from before it have passed.
        let t0 = fixes[first].t_ns + 5_000_000_000;
        let after: Vec<f64> = fixes
            .iter()
            .zip(&errors)
            .filter(|(f, _)| f.t_ns > t0)
            .map(|(_, e)| *e)
            .collect();
        let baseline: Vec<f64> = without_fixes
            .iter()
            .zip(&without)
            .filter(|(f, _)| f.t_ns > t0)
            .map(|(_, e)| *e)
            .collect();
        eprintln!(
            "RMS after exclusion {:.3} m, without R3 {:.3} m ({} and {} fixes)",
            rms(&after),
            rms(&baseline),
            after.len(),
            baseline.len()
        );
        assert!(
            rms(&after) < 1.05 * rms(&baseline),
            "after exclusion {} without R3 {}",
            rms(&after),
            rms(&baseline)
        );
        assert!(after.len() as f64 > 0.95 * baseline.len() as f64);
    }

    #[test]
    fn healthy_sensors_are_never_excluded() {
        let (fixes, _) = run_filtered(900.0, |sc| sc.simulation.spurious_rate_hz = 0.05, |_| true);
        assert!(fixes.len() > 3000);
        if let Some(f) = fixes.iter().find(|f| !f.excluded_sensors.is_empty()) {
            panic!(
                "{:?} excluded at {} of {}",
                f.excluded_sensors, f.t_ns, f.emitter
            );
        }
    }

    #[test]
    fn a_sensor_with_a_one_millisecond_clock_offset_is_excluded_and_accuracy_holds() {
        let r3 = SensorIndex(2);
        // Normal accuracy without that sensor: its hits never sent.
        let (_, without) = run_filtered(120.0, |_| {}, |h| h.sensor != r3);
        let (fixes, biased) = run(120.0, |sc| {
            sc.simulation.clock_offsets_s[r3.get()] = 1e-3;
        });
        let excluding = fixes
            .iter()
            .filter(|f| f.excluded.iter().any(|h| h.sensor == r3))
            .count();
        // Windows where R3 was seen mostly exclude it (the rest are fixes where it
        // was not in the window, or nofixes).
        let with_r3_seen = fixes
            .iter()
            .filter(|f| f.sensors.contains(&r3) || f.excluded.iter().any(|h| h.sensor == r3))
            .count();
        assert!(
            excluding as f64 > 0.8 * with_r3_seen as f64,
            "{excluding} of {with_r3_seen}"
        );
        // Hit-by-hit exclusion leaves windows where a single biased hit is partly
        // absorbed by the fit; judging the sensor over many windows (sensor health,
        // a later stage) removes the rest.
        assert!(
            rms(&biased) < 1.4 * rms(&without),
            "without R3 {} with R3 biased {}",
            rms(&without),
            rms(&biased)
        );
    }
}
