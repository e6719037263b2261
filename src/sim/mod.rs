//! The forward model (pure, seeded): scenario files, vessel tracks and the hit
//! streams a network of MRDs would log, with the matching truth.
//!
//! Beam model: the antenna turns at its own period (optionally jittered per
//! rotation) relative to the bow, so the beam's bearing over ground is
//! `heading(t) + antenna(t)` and the vessel's rate of turn adds to the antenna's
//! rate. Sensor `s` is hit when the beam's bearing equals the bearing of `s` from
//! the vessel at that instant; the hit is logged after the propagation delay, with
//! Gaussian timing noise and the sensor's clock offset. Detections may be missed,
//! and spurious hits arrive as a Poisson process.

pub mod track;

use std::collections::HashMap;
use std::f64::consts::TAU;

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;

use crate::config::{Config, ConfigError, Rotation};
use crate::model::{EmitterId, Hit, SensorIndex, NS_PER_S};
use crate::solver::geometry::{bearing, wrap_centered};
use track::{Track, TrackError, VesselState};

/// Speed of light, m/s: the beam's propagation delay is `range / c`.
pub const SPEED_OF_LIGHT_MPS: f64 = 299_792_458.0;

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("invalid scenario TOML: {0}")]
    Toml(#[from] toml::de::Error),
    #[error("the scenario has no [simulation] table")]
    NoSimulation,
    #[error("vessel {emitter:?}: {source}")]
    Track { emitter: String, source: TrackError },
    #[error("vessel {emitter:?}: waypoint {index}: {source}")]
    Waypoint {
        emitter: String,
        index: usize,
        source: crate::geo::GeoError,
    },
    #[error("vessel {emitter:?}: {what}")]
    Vessel { emitter: String, what: String },
    #[error("clock offset for unknown sensor {0:?}")]
    UnknownSensor(String),
    #[error("{key} must be {requirement}")]
    OutOfRange {
        key: &'static str,
        requirement: &'static str,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimulation {
    /// Instant the simulation starts, ns since the Unix epoch.
    pub start_ns: i64,
    pub duration_s: f64,
    #[serde(default)]
    pub seed: u64,
    /// Actual timing noise of the hits; defaults to each sensor's configured sigma.
    pub timing_sigma_s: Option<f64>,
    #[serde(default = "yes")]
    pub propagation_delay: bool,
    #[serde(default)]
    pub missed_detection_prob: f64,
    /// Spurious hits per sensor per emitter per second.
    #[serde(default)]
    pub spurious_rate_hz: f64,
    /// Per-sensor clock offsets, seconds (a sensor's clock runs ahead by this much).
    #[serde(default)]
    pub clock_offsets_s: HashMap<String, f64>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawVessel {
    pub emitter: String,
    #[serde(default)]
    pub name: String,
    /// Antenna rotation period relative to the hull, seconds.
    pub period_s: f64,
    /// 1-sigma rotation-to-rotation variation of the antenna period, seconds.
    #[serde(default)]
    pub period_jitter_s: f64,
    /// `[lat, lon]` pairs, degrees. One waypoint: a vessel at anchor.
    pub waypoints: Vec<[f64; 2]>,
    #[serde(default)]
    pub speed_mps: f64,
    /// Rate of turn at the waypoints, degrees per second.
    #[serde(default = "default_turn_rate")]
    pub turn_rate_deg_s: f64,
    /// Return to the first waypoint and go round again.
    #[serde(default, rename = "loop")]
    pub looped: bool,
    /// Seconds of the track already run at the start of the simulation.
    #[serde(default)]
    pub start_offset_s: f64,
    /// Heading of a vessel at anchor, degrees.
    #[serde(default)]
    pub heading_deg: f64,
}

fn default_turn_rate() -> f64 {
    3.0
}

/// Simulation parameters, validated.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub start_ns: i64,
    pub duration_s: f64,
    pub seed: u64,
    /// Per-sensor actual timing noise, seconds.
    pub timing_sigma_s: Vec<f64>,
    pub propagation_delay: bool,
    pub missed_detection_prob: f64,
    pub spurious_rate_hz: f64,
    pub clock_offsets_s: Vec<f64>,
}

/// One simulated emitter.
#[derive(Debug, Clone)]
pub struct Vessel {
    pub emitter: EmitterId,
    pub name: String,
    pub period_s: f64,
    pub period_jitter_s: f64,
    pub track: Track,
    pub start_offset_s: f64,
    /// The waypoints the track was built from, local plane metres.
    pub waypoints_m: Vec<Vector2<f64>>,
    pub looped: bool,
}

impl Vessel {
    /// The vessel's state at `t_ns` (ns since the epoch) for a run starting at
    /// `start_ns`.
    #[must_use]
    pub fn state_at(&self, start_ns: i64, t_ns: i64) -> VesselState {
        self.track
            .state(self.start_offset_s + (t_ns - start_ns) as f64 / NS_PER_S)
    }
}

/// A network, its radars' vessels and how to simulate them.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub config: Config,
    pub simulation: Simulation,
    pub vessels: Vec<Vessel>,
}

#[derive(Deserialize)]
struct ScenarioTables {
    simulation: Option<RawSimulation>,
    #[serde(default)]
    vessels: Vec<RawVessel>,
}

impl Scenario {
    /// Parses a scenario file: a service config plus `[simulation]` and
    /// `[[vessels]]`.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let config = Config::from_toml(text)?;
        let mut table: toml::Table = toml::from_str(text)?;
        table.retain(|k, _| crate::config::SCENARIO_KEYS.contains(&k));
        let tables: ScenarioTables = toml::Value::Table(table).try_into()?;
        let raw_sim = tables.simulation.ok_or(ScenarioError::NoSimulation)?;
        Self::build(config, raw_sim, &tables.vessels)
    }

    /// Validates simulation parameters and vessels against a network.
    pub fn build(
        config: Config,
        raw: RawSimulation,
        raw_vessels: &[RawVessel],
    ) -> Result<Self, ScenarioError> {
        let net = &config.network;
        if !(raw.duration_s > 0.0 && raw.duration_s.is_finite()) {
            return Err(ScenarioError::OutOfRange {
                key: "simulation.duration_s",
                requirement: "positive",
            });
        }
        if !(0.0..1.0).contains(&raw.missed_detection_prob) {
            return Err(ScenarioError::OutOfRange {
                key: "simulation.missed_detection_prob",
                requirement: "in [0, 1)",
            });
        }
        if !(raw.spurious_rate_hz >= 0.0 && raw.spurious_rate_hz.is_finite()) {
            return Err(ScenarioError::OutOfRange {
                key: "simulation.spurious_rate_hz",
                requirement: "non-negative",
            });
        }
        let mut clock_offsets_s = vec![0.0; net.len()];
        for (id, off) in &raw.clock_offsets_s {
            let i = net
                .index_of(id)
                .ok_or_else(|| ScenarioError::UnknownSensor(id.clone()))?;
            clock_offsets_s[i.get()] = *off;
        }
        let timing_sigma_s = match raw.timing_sigma_s {
            Some(s) if s >= 0.0 && s.is_finite() => vec![s; net.len()],
            Some(_) => {
                return Err(ScenarioError::OutOfRange {
                    key: "simulation.timing_sigma_s",
                    requirement: "non-negative",
                })
            }
            None => net.timing_sigma_s.clone(),
        };
        let mut vessels = Vec::with_capacity(raw_vessels.len());
        for v in raw_vessels {
            let err = |what: &str| ScenarioError::Vessel {
                emitter: v.emitter.clone(),
                what: what.to_owned(),
            };
            if !(v.period_s > 0.0 && v.period_s.is_finite()) {
                return Err(err("period_s must be positive"));
            }
            if v.waypoints.is_empty() {
                return Err(err("needs at least one waypoint"));
            }
            let mut pts = Vec::with_capacity(v.waypoints.len());
            for (index, [lat, lon]) in v.waypoints.iter().enumerate() {
                pts.push(
                    net.to_local(*lat, *lon)
                        .map_err(|source| ScenarioError::Waypoint {
                            emitter: v.emitter.clone(),
                            index,
                            source,
                        })?,
                );
            }
            let track = if pts.len() == 1 {
                Track::fixed(pts[0], v.heading_deg.to_radians())
            } else {
                Track::through(&pts, v.speed_mps, v.turn_rate_deg_s.to_radians(), v.looped)
                    .map_err(|source| ScenarioError::Track {
                        emitter: v.emitter.clone(),
                        source,
                    })?
            };
            vessels.push(Vessel {
                emitter: EmitterId::new(&v.emitter),
                name: v.name.clone(),
                period_s: v.period_s,
                period_jitter_s: v.period_jitter_s.max(0.0),
                track,
                start_offset_s: v.start_offset_s,
                waypoints_m: pts,
                looped: v.looped,
            });
        }
        Ok(Self {
            config,
            simulation: Simulation {
                start_ns: raw.start_ns,
                duration_s: raw.duration_s,
                seed: raw.seed,
                timing_sigma_s,
                propagation_delay: raw.propagation_delay,
                missed_detection_prob: raw.missed_detection_prob,
                spurious_rate_hz: raw.spurious_rate_hz,
                clock_offsets_s,
            },
            vessels,
        })
    }

    /// Simulates every vessel; hits come back sorted by time, with the truth at
    /// each true hit's beam-pointing instant.
    #[must_use]
    pub fn run(&self) -> SimOutput {
        let mut out = SimOutput::default();
        for (i, v) in self.vessels.iter().enumerate() {
            let mut rng =
                ChaCha8Rng::seed_from_u64(self.simulation.seed ^ (0x9E37_79B9 * (i as u64 + 1)));
            simulate_vessel(self, v, &mut rng, &mut out);
        }
        // Stable: equal instants keep the per-vessel order.
        out.hits.sort_by_key(|h| h.t_ns);
        out.truth.sort_by_key(|t| t.t_ns);
        out
    }
}

/// What a run produced.
#[derive(Debug, Clone, Default)]
pub struct SimOutput {
    pub hits: Vec<Hit>,
    pub truth: Vec<Truth>,
    /// Hits that were missed detections (not in `hits`).
    pub missed: usize,
    /// Spurious hits included in `hits`.
    pub spurious: usize,
}

/// Where a vessel was when its beam pointed at a sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub emitter: EmitterId,
    pub sensor: SensorIndex,
    /// Beam-pointing instant, ns since the epoch.
    pub t_ns: i64,
    pub state: VesselState,
}

/// Antenna angle relative to the bow: whole rotations plus a fraction, with each
/// rotation's period drawn once.
struct Antenna {
    /// Start instant (s from the run's start) of each rotation.
    starts_s: Vec<f64>,
    phase0: f64,
}

impl Antenna {
    fn new(period_s: f64, jitter_s: f64, duration_s: f64, rng: &mut ChaCha8Rng) -> Self {
        let jitter = Normal::new(0.0, jitter_s.max(0.0)).ok();
        let phase0 = rng.random::<f64>();
        // Start one rotation early so that t = 0 is inside the schedule.
        let mut t = -period_s * (1.0 + phase0);
        let mut starts_s = Vec::new();
        while t < duration_s + 2.0 * period_s {
            starts_s.push(t);
            let p = period_s + jitter.as_ref().map_or(0.0, |n| n.sample(rng));
            t += p.max(0.5 * period_s);
        }
        starts_s.push(t);
        Self { starts_s, phase0 }
    }

    /// Antenna angle in rotations (continuous, increasing) at `t_s`.
    fn turns(&self, t_s: f64) -> f64 {
        let i = self
            .starts_s
            .partition_point(|&s| s <= t_s)
            .clamp(1, self.starts_s.len() - 1)
            - 1;
        let (a, b) = (self.starts_s[i], self.starts_s[i + 1]);
        i as f64 + (t_s - a) / (b - a) + self.phase0
    }
}

fn simulate_vessel(sc: &Scenario, v: &Vessel, rng: &mut ChaCha8Rng, out: &mut SimOutput) {
    let sim = &sc.simulation;
    let net = &sc.config.network;
    let sign = match sc.config.radar.rotation {
        Rotation::Clockwise => 1.0,
        Rotation::Counterclockwise => -1.0,
    };
    let antenna = Antenna::new(v.period_s, v.period_jitter_s, sim.duration_s, rng);
    let normal = Normal::new(0.0, 1.0).ok();
    // Beam minus sensor bearing, in rotations, for sensor position `s` at `t_s`.
    let offset = |s: Vector2<f64>, t_s: f64| -> (f64, VesselState) {
        let st = v.track.state(v.start_offset_s + t_s);
        let beam = st.heading_rad / TAU + sign * antenna.turns(t_s);
        let target = bearing(st.position_m, s) / TAU;
        (sign * (beam - target), st)
    };
    for (si, s) in net.positions_m.iter().enumerate() {
        let sensor = SensorIndex(u16::try_from(si).unwrap_or(u16::MAX));
        // Pointing instants: where the offset passes whole rotations, found one
        // rotation after another from the first after t = 0.
        let (o0, _) = offset(*s, 0.0);
        let mut guess = (1.0 - o0.rem_euclid(1.0)) * v.period_s;
        let mut previous = f64::NEG_INFINITY;
        loop {
            if guess > sim.duration_s + 2.0 * v.period_s {
                break;
            }
            let Some((t, st)) = solve_crossing(&offset, *s, guess, v.period_s) else {
                // No crossing near here (the vessel sweeps past the sensor faster
                // than the beam): try one rotation on.
                guess += v.period_s;
                continue;
            };
            if t <= previous + 0.5 * v.period_s {
                // Converged back onto the last crossing: look further on.
                guess += 0.5 * v.period_s;
                continue;
            }
            if t > sim.duration_s {
                break;
            }
            previous = t;
            guess = t + v.period_s;
            if t < 0.0 {
                continue;
            }
            let t_ns = sim.start_ns + (t * NS_PER_S).round() as i64;
            out.truth.push(Truth {
                emitter: v.emitter.clone(),
                sensor,
                t_ns,
                state: st,
            });
            if rng.random::<f64>() < sim.missed_detection_prob {
                out.missed += 1;
                continue;
            }
            let delay = if sim.propagation_delay {
                (s - st.position_m).norm() / SPEED_OF_LIGHT_MPS
            } else {
                0.0
            };
            let noise = normal.as_ref().map_or(0.0, |n| n.sample(rng)) * sim.timing_sigma_s[si];
            let logged = t + delay + noise + sim.clock_offsets_s[si];
            out.hits.push(Hit {
                sensor,
                emitter: v.emitter.clone(),
                t_ns: sim.start_ns + (logged * NS_PER_S).round() as i64,
                seq: None,
                rssi_dbm: None,
            });
        }
        // Spurious hits: a Poisson process over the run.
        if sim.spurious_rate_hz > 0.0 {
            let mut t = 0.0;
            loop {
                t += -(1.0 - rng.random::<f64>()).ln() / sim.spurious_rate_hz;
                if t > sim.duration_s {
                    break;
                }
                out.spurious += 1;
                out.hits.push(Hit {
                    sensor,
                    emitter: v.emitter.clone(),
                    t_ns: sim.start_ns + (t * NS_PER_S).round() as i64,
                    seq: None,
                    rssi_dbm: None,
                });
            }
        }
    }
}

/// Finds the `t` nearest `guess` where the beam points at `s`: where
/// `offset(s, t)` passes a whole number of rotations. Newton's method on the offset
/// wrapped into half a rotation (bearings jump by a whole turn at south), with the
/// slope measured numerically; exact to well under a nanosecond.
fn solve_crossing(
    offset: &dyn Fn(Vector2<f64>, f64) -> (f64, VesselState),
    s: Vector2<f64>,
    guess: f64,
    period_s: f64,
) -> Option<(f64, VesselState)> {
    let mut t = guess;
    let h = 1e-4;
    for _ in 0..50 {
        let (f, st) = offset(s, t);
        let err = wrap_centered(f, 1.0);
        let (f2, _) = offset(s, t + h);
        let slope = wrap_centered(f2 - f, 1.0) / h;
        if !(slope > 0.0) {
            return None;
        }
        let step = err / slope;
        if step.abs() < 1e-12 {
            return Some((t, st));
        }
        t -= step;
        if !t.is_finite() || (t - guess).abs() > 2.0 * period_s {
            return None;
        }
    }
    None
}
