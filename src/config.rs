//! Configuration: the TOML file as written ([`RawConfig`], serde, unknown keys
//! rejected) and the validated [`Config`] the rest of the program is given.
//!
//! Parse, don't validate: every later stage can rely on a `Config` having at least
//! three distinct sensors, finite coordinates, positive sigmas and a usable frame.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector2;
use serde::Deserialize;

use crate::geo::{GeoError, InverseLattice, UtmFrame};
use crate::model::{FastMap, SensorIndex};
use crate::records::JsonIds;
use crate::solver::geometry::{chi2_upper_quantile, Chi2Table};

pub mod dashboard;
pub use dashboard::DashboardConfig;

/// The default configuration compiled into the binary: the Rhine scenario, so that
/// `beamfix demo` and the tests run without any file.
pub const EMBEDDED_DEFAULT: &str = include_str!("../config/scenarios/rhine.toml");

/// Top-level keys that belong to a scenario (the simulator) rather than to the
/// positioning service; a service config ignores them so one file can serve both.
pub const SCENARIO_KEYS: [&str; 2] = ["simulation", "vessels"];

/// Top-level keys that configure the daemon around the core (`[server]`,
/// `[tracking]`). They are parsed on their own, so [`RawConfig`] keeps its shape.
pub const DAEMON_KEYS: [&str; 2] = ["server", "tracking"];

/// Top-level keys of the hardening settings (`[auth]`, `[limits]`, `[api]`),
/// parsed on their own like [`DAEMON_KEYS`].
pub const HARDENING_KEYS: [&str; 3] = ["auth", "limits", "api"];

/// Prefix of the environment variables that override file keys:
/// `BEAMFIX_SERVER__HTTP_ADDR=0.0.0.0:8080` sets `server.http_addr`.
pub const ENV_PREFIX: &str = "BEAMFIX_";

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("invalid TOML: {0}")]
    Toml(#[from] toml::de::Error),
    #[error("need at least {needed} sensors, got {got}")]
    TooFewSensors { needed: usize, got: usize },
    #[error("sensor id {id:?} appears twice")]
    DuplicateSensor { id: String },
    #[error("sensor {id:?}: {source}")]
    SensorPosition { id: String, source: GeoError },
    #[error("{key} must be {requirement}, got {value}")]
    OutOfRange {
        key: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error("coordinate frame: {0}")]
    Frame(#[from] GeoError),
    #[error("environment variable {name}: {reason}")]
    Env { name: String, reason: &'static str },
    #[error("{key} must not be empty")]
    Empty { key: &'static str },
    #[error(transparent)]
    Auth(#[from] crate::auth::AuthConfigError),
    #[error(transparent)]
    Limits(#[from] crate::admission::LimitsError),
    #[error(transparent)]
    Api(#[from] crate::api_access::ApiConfigError),
}

// ---------------------------------------------------------------------------
// The file as written.

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    #[serde(default)]
    pub network: RawNetwork,
    pub radar: RawRadar,
    #[serde(default)]
    pub grouping: RawGrouping,
    #[serde(default)]
    pub solver: RawSolver,
    pub sensors: Vec<RawSensor>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNetwork {
    #[serde(default)]
    pub name: String,
    /// UTM zone number to use instead of the one containing the sensors' centroid.
    pub utm_zone: Option<u8>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRadar {
    /// 1-sigma timing error of one hit, seconds.
    pub timing_sigma_s: f64,
    #[serde(default)]
    pub rotation: Rotation,
    /// When set, every emitter's rotation period is taken as known and not estimated.
    pub period_s: Option<f64>,
    #[serde(default = "default_period_min_s")]
    pub period_min_s: f64,
    #[serde(default = "default_period_max_s")]
    pub period_max_s: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rotation {
    /// Seen from above, as nearly every marine radar turns.
    #[default]
    Clockwise,
    Counterclockwise,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGrouping {
    /// How many rotations of hits the least-squares solver sees per fix.
    #[serde(default = "default_window_rotations")]
    pub window_rotations: u32,
    /// How far (milliseconds) a hit may arrive behind the newest hit of its emitter.
    #[serde(default = "default_reorder_window_ms")]
    pub reorder_window_ms: u64,
    /// Two hits of one sensor and emitter closer than this are duplicates.
    #[serde(default = "default_duplicate_window_ms")]
    pub duplicate_window_ms: u64,
    /// An emitter with no hit for this long is forgotten.
    #[serde(default = "default_emitter_timeout_s")]
    pub emitter_timeout_s: f64,
}

impl Default for RawGrouping {
    fn default() -> Self {
        Self {
            window_rotations: default_window_rotations(),
            reorder_window_ms: default_reorder_window_ms(),
            duplicate_window_ms: default_duplicate_window_ms(),
            emitter_timeout_s: default_emitter_timeout_s(),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSolver {
    #[serde(default)]
    pub method: Method,
    #[serde(default)]
    pub motion: MotionModel,
    /// A fix whose DRMS exceeds this is reported as a no-fix, not published.
    #[serde(default = "default_max_drms_m")]
    pub max_drms_m: f64,
    /// A fix whose geometric dilution exceeds this is reported as degenerate.
    #[serde(default = "default_max_hdop")]
    pub max_hdop: f64,
    /// Probability that the residual test flags a window with no bad hit.
    #[serde(default = "default_integrity_false_alarm")]
    pub integrity_false_alarm: f64,
    /// At most this many hits are excluded from one window.
    #[serde(default = "default_max_exclusions")]
    pub max_exclusions: u32,
}

impl Default for RawSolver {
    fn default() -> Self {
        Self {
            method: Method::default(),
            motion: MotionModel::default(),
            max_drms_m: default_max_drms_m(),
            max_hdop: default_max_hdop(),
            integrity_false_alarm: default_integrity_false_alarm(),
            max_exclusions: default_max_exclusions(),
        }
    }
}

/// Which estimator turns a window of hits into a fix.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Weighted nonlinear least squares over all hits of the window.
    #[default]
    Wls,
    /// The seed paper's circle intersection and covariance fusion, corrected.
    Paper,
    /// The paper's method as printed (mirror circle centre, swapped ellipse axes,
    /// the halved radius derivative), for comparison with its published figures.
    PaperPrinted,
}

impl Method {
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Wls => "wls",
            Self::Paper => "paper",
            Self::PaperPrinted => "paper_printed",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "wls" => Ok(Self::Wls),
            "paper" => Ok(Self::Paper),
            "paper_printed" | "paper-printed" => Ok(Self::PaperPrinted),
            other => Err(format!(
                "unknown method {other:?} (expected wls, paper or paper_printed)"
            )),
        }
    }
}

/// The vessel motion the least-squares solver fits over a window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionModel {
    /// Fit a velocity and a rate of turn; keep each only when it is statistically
    /// significant.
    #[default]
    Auto,
    Static,
    ConstantVelocity,
    ConstantTurn,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensor {
    pub id: String,
    pub lat: f64,
    pub lon: f64,
    /// Overrides `radar.timing_sigma_s` for this sensor.
    pub timing_sigma_s: Option<f64>,
}

fn default_period_min_s() -> f64 {
    1.0
}
fn default_period_max_s() -> f64 {
    4.0
}
fn default_window_rotations() -> u32 {
    2
}
fn default_reorder_window_ms() -> u64 {
    500
}
fn default_duplicate_window_ms() -> u64 {
    5
}
fn default_emitter_timeout_s() -> f64 {
    60.0
}
fn default_max_drms_m() -> f64 {
    1000.0
}
fn default_max_hdop() -> f64 {
    1000.0
}
fn default_integrity_false_alarm() -> f64 {
    1e-3
}
fn default_max_exclusions() -> u32 {
    2
}

// ---------------------------------------------------------------------------
// The validated configuration.

/// Sensors in a network up to which [`Network::index_of`] compares ids in turn
/// instead of hashing (ids are unique, so both find the same index).
const LINEAR_LOOKUP_MAX_SENSORS: usize = 16;

/// The sensor network in the plane frame the solver works in.
///
/// Positions are metres east and north of `origin_m` (the UTM coordinates of the
/// sensors' centroid), which keeps the solver's numbers small and well conditioned.
#[derive(Debug, Clone)]
pub struct Network {
    pub name: String,
    pub frame: UtmFrame,
    /// UTM (easting, northing) of the local origin, metres.
    pub origin_m: Vector2<f64>,
    pub ids: Vec<String>,
    pub lat_lon_deg: Vec<(f64, f64)>,
    /// Sensor positions relative to `origin_m`, metres (east, north).
    pub positions_m: Vec<Vector2<f64>>,
    /// Per-sensor 1-sigma timing error, seconds.
    pub timing_sigma_s: Vec<f64>,
    index: FastMap<String, SensorIndex>,
    /// `ids` as JSON strings, for the fix line.
    ids_json: JsonIds,
    /// [`Network::to_geodetic`] within reach of the sensors.
    inverse: Option<InverseLattice>,
}

impl Network {
    /// The index of a sensor id, if the network has it. A network of at most
    /// `LINEAR_LOOKUP_MAX_SENSORS` sensors compares the ids in turn, which costs
    /// less than hashing the id; a larger one looks it up in its hash map.
    #[must_use]
    #[inline]
    pub fn index_of(&self, id: &str) -> Option<SensorIndex> {
        if self.ids.len() <= LINEAR_LOOKUP_MAX_SENSORS {
            let i = self.ids.iter().position(|s| s == id)?;
            return u16::try_from(i).ok().map(SensorIndex);
        }
        self.index.get(id).copied()
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// The ids as JSON strings, quoted and escaped, in the order of `ids`.
    #[must_use]
    pub fn ids_json(&self) -> &JsonIds {
        &self.ids_json
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    #[must_use]
    pub fn id(&self, sensor: SensorIndex) -> &str {
        &self.ids[sensor.get()]
    }

    #[must_use]
    pub fn position(&self, sensor: SensorIndex) -> Vector2<f64> {
        self.positions_m[sensor.get()]
    }

    /// Local plane position (metres from the origin) of a geodetic point.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> Result<Vector2<f64>, GeoError> {
        let (e, n) = self.frame.to_plane(lat_deg, lon_deg)?;
        Ok(Vector2::new(e, n) - self.origin_m)
    }

    /// UTM easting/northing (metres) of a local plane position.
    #[must_use]
    pub fn to_utm(&self, local_m: Vector2<f64>) -> Vector2<f64> {
        local_m + self.origin_m
    }

    /// Geodetic (lat, lon) in degrees of a local plane position: within reach
    /// of the sensors interpolated on the network's [`InverseLattice`] (within
    /// 0.1 um of the exact inverse up to 70 degrees of latitude, 1 um to the
    /// domain's edges), elsewhere [`UtmFrame::to_geodetic`].
    pub fn to_geodetic(&self, local_m: Vector2<f64>) -> Result<(f64, f64), GeoError> {
        let utm = self.to_utm(local_m);
        if let Some(lat_lon) = self
            .inverse
            .as_ref()
            .and_then(|l| l.to_geodetic(utm.x, utm.y))
        {
            return Ok(lat_lon);
        }
        self.frame.to_geodetic(utm.x, utm.y)
    }

    /// Builds a network from sensor ids and geodetic positions, in the zone of
    /// their centroid (or `zone_override`).
    pub fn new(
        name: &str,
        sensors: &[RawSensor],
        default_sigma_s: f64,
        zone_override: Option<u8>,
    ) -> Result<Self, ConfigError> {
        if sensors.len() < 3 {
            return Err(ConfigError::TooFewSensors {
                needed: 3,
                got: sensors.len(),
            });
        }
        if sensors.len() > usize::from(u16::MAX) {
            return Err(ConfigError::OutOfRange {
                key: "sensors",
                requirement: "at most 65535 entries",
                value: sensors.len() as f64,
            });
        }
        let lat_lon_deg: Vec<(f64, f64)> = sensors.iter().map(|s| (s.lat, s.lon)).collect();
        let mut frame = UtmFrame::for_points(&lat_lon_deg)?;
        if let Some(number) = zone_override {
            if !(1..=60).contains(&number) {
                return Err(ConfigError::OutOfRange {
                    key: "network.utm_zone",
                    requirement: "between 1 and 60",
                    value: f64::from(number),
                });
            }
            let mut zone = frame.zone();
            zone.number = number;
            frame = UtmFrame::new(zone);
        }
        let mut utm = Vec::with_capacity(sensors.len());
        let mut index = FastMap::with_capacity_and_hasher(sensors.len(), Default::default());
        let mut timing_sigma_s = Vec::with_capacity(sensors.len());
        for (i, s) in sensors.iter().enumerate() {
            let (e, n) =
                frame
                    .to_plane(s.lat, s.lon)
                    .map_err(|source| ConfigError::SensorPosition {
                        id: s.id.clone(),
                        source,
                    })?;
            utm.push(Vector2::new(e, n));
            let idx = SensorIndex(u16::try_from(i).unwrap_or(u16::MAX));
            if index.insert(s.id.clone(), idx).is_some() {
                return Err(ConfigError::DuplicateSensor { id: s.id.clone() });
            }
            let sigma = s.timing_sigma_s.unwrap_or(default_sigma_s);
            check_positive("sensors.timing_sigma_s", sigma)?;
            timing_sigma_s.push(sigma);
        }
        let origin_m = utm.iter().fold(Vector2::zeros(), |acc, p| acc + p) / utm.len() as f64;
        // Round the origin to whole metres so that local coordinates are exact
        // offsets a person can check by hand.
        let origin_m = origin_m.map(f64::round);
        let utm_pairs: Vec<(f64, f64)> = utm.iter().map(|p| (p.x, p.y)).collect();
        let inverse = InverseLattice::around(&frame, &utm_pairs);
        let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
        Ok(Self {
            name: name.to_owned(),
            frame,
            origin_m,
            ids_json: JsonIds::of(&ids),
            ids,
            lat_lon_deg,
            positions_m: utm.iter().map(|p| p - origin_m).collect(),
            timing_sigma_s,
            index,
            inverse,
        })
    }
}

/// Radar assumptions shared by every emitter.
#[derive(Debug, Clone)]
pub struct RadarConfig {
    pub timing_sigma_s: f64,
    pub rotation: Rotation,
    pub known_period_s: Option<f64>,
    pub period_min_s: f64,
    pub period_max_s: f64,
}

/// How hits are grouped into windows.
#[derive(Debug, Clone)]
pub struct GroupingConfig {
    pub window_rotations: u32,
    pub reorder_window_ns: i64,
    pub duplicate_window_ns: i64,
    pub emitter_timeout_ns: i64,
}

/// How windows are solved.
#[derive(Debug, Clone)]
pub struct SolverConfig {
    pub method: Method,
    pub motion: MotionModel,
    pub max_drms_m: f64,
    pub max_hdop: f64,
    pub integrity_false_alarm: f64,
    pub max_exclusions: u32,
    /// Chi-square thresholds of the integrity test at `integrity_false_alarm`.
    pub integrity_thresholds: Chi2Table,
}

impl SolverConfig {
    /// Solver settings with the integrity test's table computed.
    #[must_use]
    pub fn new(
        method: Method,
        motion: MotionModel,
        max_drms_m: f64,
        max_hdop: f64,
        integrity_false_alarm: f64,
        max_exclusions: u32,
    ) -> Self {
        Self {
            method,
            motion,
            max_drms_m,
            max_hdop,
            integrity_false_alarm,
            max_exclusions,
            integrity_thresholds: Chi2Table::new(integrity_false_alarm),
        }
    }
}

/// The validated configuration of the positioning core.
#[derive(Debug, Clone)]
pub struct Config {
    pub network: Network,
    pub radar: RadarConfig,
    pub grouping: GroupingConfig,
    pub solver: SolverConfig,
    /// The daemon's listeners, queues and timeouts (`[server]`).
    pub server: ServerConfig,
    /// The per-vessel motion filter (`[tracking]`).
    pub tracking: TrackingConfig,
    /// The operator page (`[dashboard]`).
    pub dashboard: DashboardConfig,
    /// Network planning and the expenditure model (`[plan]`, `[cost]`).
    pub plan: crate::plan::settings::PlanSettings,
    /// The SQLite recording of hits and fixes (`[recording]`).
    pub recording: RecordingConfig,
    /// The effective configuration as TOML (the file with its environment
    /// overrides, scenario tables removed), which a recording keeps so that replay
    /// needs no other file; empty for a config not made from TOML text.
    pub source_toml: Arc<str>,
    /// Sensor keys and whether unsigned hits are accepted (`[auth]`).
    pub auth: crate::auth::AuthConfig,
    /// Rate limits and caps against hostile input (`[limits]`).
    pub limits: crate::admission::LimitsConfig,
    /// Who may use the HTTP API, and from which web origins (`[api]`).
    pub api: crate::api_access::ApiConfig,
}

/// `server.shed_from_queue_share`, if in range: above 0, at most 1 (never shed).
pub fn checked_shed_from_queue_share(share: f64) -> Result<f64, ConfigError> {
    if share > 0.0 && share <= 1.0 {
        Ok(share)
    } else {
        Err(ConfigError::OutOfRange {
            key: "server.shed_from_queue_share",
            requirement: "above 0 and at most 1 (1: never shed)",
            value: share,
        })
    }
}

/// `server.shed_max_one_in`, if in range: 1 to 64.
pub fn checked_shed_max_one_in(one_in: u32) -> Result<u32, ConfigError> {
    if (1..=64).contains(&one_in) {
        Ok(one_in)
    } else {
        Err(ConfigError::OutOfRange {
            key: "server.shed_max_one_in",
            requirement: "between 1 and 64",
            value: f64::from(one_in),
        })
    }
}

fn check_positive(key: &'static str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key,
            requirement: "a positive finite number",
            value,
        })
    }
}

impl Config {
    /// Reads and validates a config (or scenario) file.
    pub fn from_path(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// The embedded default (the Rhine scenario's network).
    pub fn embedded_default() -> Result<Self, ConfigError> {
        Self::from_toml(EMBEDDED_DEFAULT)
    }

    /// Parses and validates TOML text; scenario-only tables are ignored.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        Self::from_toml_with_env(text, std::iter::empty())
    }

    /// Parses TOML text with `BEAMFIX_SECTION__KEY` overrides applied on top
    /// (see [`apply_env_overrides`]); `vars` is normally `std::env::vars()`.
    pub fn from_toml_with_env(
        text: &str,
        vars: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Self, ConfigError> {
        let mut table: toml::Table = toml::from_str(text)?;
        apply_env_overrides(&mut table, vars)?;
        for key in SCENARIO_KEYS {
            table.remove(key);
        }
        // What a recording keeps for replay: everything but the secrets (sensor
        // keys, API tokens), which replay does not need.
        let source_toml: Arc<str> = {
            let mut kept = table.clone();
            kept.remove("auth");
            kept.remove("api");
            toml::to_string(&kept).unwrap_or_default().into()
        };
        let raw_server: RawServer = match table.remove("server") {
            Some(v) => v.try_into()?,
            None => RawServer::default(),
        };
        let raw_tracking: RawTracking = match table.remove("tracking") {
            Some(v) => v.try_into()?,
            None => RawTracking::default(),
        };
        let raw_dashboard: dashboard::RawDashboard = match table.remove("dashboard") {
            Some(v) => v.try_into()?,
            None => dashboard::RawDashboard::default(),
        };
        let plan = crate::plan::settings::PlanSettings::take_from(&mut table)?;
        let raw_recording: RawRecording = match table.remove(RECORDING_KEY) {
            Some(v) => v.try_into()?,
            None => RawRecording::default(),
        };
        let raw_auth: crate::auth::RawAuth = match table.remove("auth") {
            Some(v) => v.try_into()?,
            None => crate::auth::RawAuth::default(),
        };
        let raw_limits: crate::admission::RawLimits = match table.remove("limits") {
            Some(v) => v.try_into()?,
            None => crate::admission::RawLimits::default(),
        };
        let raw_api: crate::api_access::RawApi = match table.remove("api") {
            Some(v) => v.try_into()?,
            None => crate::api_access::RawApi::default(),
        };
        let raw: RawConfig = toml::Value::Table(table).try_into()?;
        let mut config = Self::validate(raw)?;
        config.plan = plan;
        config.server = ServerConfig::validate(&raw_server)?;
        config.tracking = TrackingConfig::validate(&raw_tracking)?;
        config.dashboard = DashboardConfig::validate(&raw_dashboard)?;
        config.recording = RecordingConfig::validate(&raw_recording)?;
        config.source_toml = source_toml;
        config.auth = crate::auth::AuthConfig::validate(&raw_auth, &config.network)?;
        config.limits = crate::admission::LimitsConfig::validate(&raw_limits)?;
        config.api = crate::api_access::ApiConfig::validate(&raw_api)?;
        Ok(config)
    }

    /// Turns a parsed file into a validated config.
    pub fn validate(raw: RawConfig) -> Result<Self, ConfigError> {
        let r = &raw.radar;
        check_positive("radar.timing_sigma_s", r.timing_sigma_s)?;
        check_positive("radar.period_min_s", r.period_min_s)?;
        check_positive("radar.period_max_s", r.period_max_s)?;
        if r.period_max_s <= r.period_min_s {
            return Err(ConfigError::OutOfRange {
                key: "radar.period_max_s",
                requirement: "greater than radar.period_min_s",
                value: r.period_max_s,
            });
        }
        if let Some(p) = r.period_s {
            check_positive("radar.period_s", p)?;
        }
        let g = &raw.grouping;
        if !(1..=8).contains(&g.window_rotations) {
            return Err(ConfigError::OutOfRange {
                key: "grouping.window_rotations",
                requirement: "between 1 and 8",
                value: f64::from(g.window_rotations),
            });
        }
        check_positive("grouping.emitter_timeout_s", g.emitter_timeout_s)?;
        let s = &raw.solver;
        check_positive("solver.max_drms_m", s.max_drms_m)?;
        check_positive("solver.max_hdop", s.max_hdop)?;
        if !(s.integrity_false_alarm > 0.0 && s.integrity_false_alarm < 0.5) {
            return Err(ConfigError::OutOfRange {
                key: "solver.integrity_false_alarm",
                requirement: "a probability in (0, 0.5)",
                value: s.integrity_false_alarm,
            });
        }
        let network = Network::new(
            &raw.network.name,
            &raw.sensors,
            r.timing_sigma_s,
            raw.network.utm_zone,
        )?;
        Ok(Self {
            network,
            radar: RadarConfig {
                timing_sigma_s: r.timing_sigma_s,
                rotation: r.rotation,
                known_period_s: r.period_s,
                period_min_s: r.period_min_s,
                period_max_s: r.period_max_s,
            },
            grouping: GroupingConfig {
                window_rotations: g.window_rotations,
                reorder_window_ns: ms_to_ns(g.reorder_window_ms),
                duplicate_window_ns: ms_to_ns(g.duplicate_window_ms),
                emitter_timeout_ns: (g.emitter_timeout_s * 1e9) as i64,
            },
            solver: SolverConfig::new(
                s.method,
                s.motion,
                s.max_drms_m,
                s.max_hdop,
                s.integrity_false_alarm,
                s.max_exclusions,
            ),
            server: ServerConfig::validate(&RawServer::default())?,
            tracking: TrackingConfig::validate(&RawTracking::default())?,
            dashboard: DashboardConfig::default(),
            plan: crate::plan::settings::PlanSettings::default(),
            recording: RecordingConfig::validate(&RawRecording::default())?,
            source_toml: Arc::from(""),
            auth: crate::auth::AuthConfig::default(),
            limits: crate::admission::LimitsConfig::default(),
            api: crate::api_access::ApiConfig::default(),
        })
    }
}

fn ms_to_ns(ms: u64) -> i64 {
    i64::try_from(ms.saturating_mul(1_000_000)).unwrap_or(i64::MAX)
}

// ---------------------------------------------------------------------------
// The daemon around the core: `[server]` and `[tracking]`, both optional.

/// The engine count `server.engine_shards = 0` (the default) stands for: one per
/// core. (On the 2-core benchmark machine one engine gives the lower latency at
/// 20,000 hits/s, from 2,000 or 8,334 vessels, but less peak ingest, and with
/// the recording on it fell behind in the soak: docs/performance.md.)
#[must_use]
pub fn auto_engine_shards() -> usize {
    std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .clamp(1, 64)
}

/// A configured engine count resolved: 0 is [`auto_engine_shards`], any other
/// count stands (its range is checked where it is read).
#[must_use]
pub fn resolve_engine_shards(configured: usize) -> usize {
    match configured {
        0 => auto_engine_shards(),
        n => n,
    }
}

/// `[server]` as written. Every key has a default, so a core config (or scenario)
/// file without the table serves as is, on loopback.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawServer {
    pub udp_addr: std::net::SocketAddr,
    pub tcp_addr: std::net::SocketAddr,
    pub http_addr: std::net::SocketAddr,
    pub metrics_addr: std::net::SocketAddr,
    pub hit_queue_capacity: usize,
    pub shed_from_queue_share: f64,
    pub shed_max_one_in: u32,
    pub engine_shards: usize,
    pub realtime_priority: u8,
    pub udp_recv_buffer_bytes: usize,
    pub tcp_max_connections: usize,
    pub tcp_idle_timeout_s: f64,
    pub http_max_body_bytes: usize,
    pub ws_max_clients: usize,
    pub ws_broadcast_capacity: usize,
    pub ws_send_queue_messages: usize,
    pub ws_max_pending_messages: usize,
    pub ws_max_stall_ms: u64,
    pub sensor_offline_after_s: f64,
    pub snapshot_interval_ms: u64,
    pub max_clock_ahead_s: f64,
    pub shutdown_grace_ms: u64,
}

impl Default for RawServer {
    fn default() -> Self {
        let loopback = |port: u16| std::net::SocketAddr::from(([127, 0, 0, 1], port));
        Self {
            udp_addr: loopback(4700),
            tcp_addr: loopback(4701),
            http_addr: loopback(8080),
            metrics_addr: loopback(9100),
            hit_queue_capacity: 65_536,
            shed_from_queue_share: 0.5,
            shed_max_one_in: 4,
            engine_shards: 0,
            realtime_priority: 0,
            udp_recv_buffer_bytes: 4 << 20,
            tcp_max_connections: 256,
            tcp_idle_timeout_s: 300.0,
            http_max_body_bytes: 4 << 20,
            ws_max_clients: 64,
            ws_broadcast_capacity: 16_384,
            ws_send_queue_messages: 16,
            ws_max_pending_messages: 65_536,
            ws_max_stall_ms: 10_000,
            sensor_offline_after_s: 30.0,
            snapshot_interval_ms: 500,
            max_clock_ahead_s: 5.0,
            shutdown_grace_ms: 5000,
        }
    }
}

/// `[tracking]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawTracking {
    pub accel_sigma_mps2: f64,
    pub initial_speed_sigma_mps: f64,
    pub gate_false_alarm: f64,
    pub reset_after_gate_failures: u32,
    pub stale_after_s: f64,
    pub expire_after_s: f64,
    pub history_points: usize,
}

impl Default for RawTracking {
    fn default() -> Self {
        Self {
            accel_sigma_mps2: 0.2,
            initial_speed_sigma_mps: 10.0,
            gate_false_alarm: 1e-4,
            reset_after_gate_failures: 3,
            stale_after_s: 10.0,
            expire_after_s: 120.0,
            history_points: 256,
        }
    }
}

/// The daemon's listeners, queue capacities and timeouts, validated.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub udp_addr: std::net::SocketAddr,
    pub tcp_addr: std::net::SocketAddr,
    pub http_addr: std::net::SocketAddr,
    pub metrics_addr: std::net::SocketAddr,
    /// Hits waiting for the engine tasks, at most (shared equally among them).
    pub hit_queue_capacity: usize,
    /// The share of an engine's queue past which it solves fewer of each
    /// emitter's windows ([`crate::engine::solve_one_in`]); 1: every window,
    /// always.
    pub shed_from_queue_share: f64,
    /// The fewest windows shedding solves: one in this many (at least 1).
    pub shed_max_one_in: u32,
    /// Engine tasks (at least one; a configured 0 is resolved by
    /// [`auto_engine_shards`]); emitters are divided among them by a hash of
    /// their id, and each task alone owns its emitters' pipeline and tracks.
    pub engine_shards: usize,
    /// 0 (the default): every thread at the ordinary policy. N (1-98): the
    /// engine threads and the runtime's workers under `SCHED_RR` at N
    /// ([`crate::sched`]).
    pub realtime_priority: u8,
    /// Requested kernel receive buffer of the UDP socket (the kernel may cap it).
    pub udp_recv_buffer_bytes: usize,
    pub tcp_max_connections: usize,
    pub tcp_idle_timeout: std::time::Duration,
    pub http_max_body_bytes: usize,
    pub ws_max_clients: usize,
    /// Messages the fan-out to WebSocket clients holds before a slow client lags.
    pub ws_broadcast_capacity: usize,
    /// Messages queued to one client's socket writer.
    pub ws_send_queue_messages: usize,
    /// Coalesced messages one client may have pending before it is disconnected.
    pub ws_max_pending_messages: usize,
    /// How long a client may accept nothing while messages wait before it is
    /// disconnected.
    pub ws_max_stall: std::time::Duration,
    pub sensor_offline_after: std::time::Duration,
    pub snapshot_interval: std::time::Duration,
    /// How far hit times may run ahead of the wall clock before they stop moving
    /// the pipeline's expiry clock (a sensor with a wrong clock cannot expire
    /// everybody else).
    pub max_clock_ahead_ns: i64,
    pub shutdown_grace: std::time::Duration,
}

impl ServerConfig {
    pub fn validate(raw: &RawServer) -> Result<Self, ConfigError> {
        let at_least_one = |key: &'static str, value: usize| {
            if value >= 1 {
                Ok(value)
            } else {
                Err(ConfigError::OutOfRange {
                    key,
                    requirement: "at least 1",
                    value: value as f64,
                })
            }
        };
        check_positive("server.tcp_idle_timeout_s", raw.tcp_idle_timeout_s)?;
        check_positive("server.sensor_offline_after_s", raw.sensor_offline_after_s)?;
        check_positive("server.max_clock_ahead_s", raw.max_clock_ahead_s)?;
        for (key, value) in [
            ("server.snapshot_interval_ms", raw.snapshot_interval_ms),
            ("server.ws_max_stall_ms", raw.ws_max_stall_ms),
        ] {
            if value == 0 {
                return Err(ConfigError::OutOfRange {
                    key,
                    requirement: "at least 1",
                    value: 0.0,
                });
            }
        }
        Ok(Self {
            udp_addr: raw.udp_addr,
            tcp_addr: raw.tcp_addr,
            http_addr: raw.http_addr,
            metrics_addr: raw.metrics_addr,
            hit_queue_capacity: at_least_one("server.hit_queue_capacity", raw.hit_queue_capacity)?,
            shed_from_queue_share: checked_shed_from_queue_share(raw.shed_from_queue_share)?,
            shed_max_one_in: checked_shed_max_one_in(raw.shed_max_one_in)?,
            engine_shards: match raw.engine_shards {
                0..=64 => resolve_engine_shards(raw.engine_shards),
                n => {
                    return Err(ConfigError::OutOfRange {
                        key: "server.engine_shards",
                        requirement: "0 (one per core) or between 1 and 64",
                        value: n as f64,
                    })
                }
            },
            realtime_priority: match raw.realtime_priority {
                p @ 0..=crate::sched::MAX_REALTIME_PRIORITY => p,
                p => {
                    return Err(ConfigError::OutOfRange {
                        key: "server.realtime_priority",
                        requirement: "0 (off) or between 1 and 98",
                        value: f64::from(p),
                    })
                }
            },
            udp_recv_buffer_bytes: raw.udp_recv_buffer_bytes,
            tcp_max_connections: at_least_one(
                "server.tcp_max_connections",
                raw.tcp_max_connections,
            )?,
            tcp_idle_timeout: std::time::Duration::from_secs_f64(raw.tcp_idle_timeout_s),
            http_max_body_bytes: at_least_one(
                "server.http_max_body_bytes",
                raw.http_max_body_bytes,
            )?,
            ws_max_clients: at_least_one("server.ws_max_clients", raw.ws_max_clients)?,
            ws_broadcast_capacity: at_least_one(
                "server.ws_broadcast_capacity",
                raw.ws_broadcast_capacity,
            )?,
            ws_send_queue_messages: at_least_one(
                "server.ws_send_queue_messages",
                raw.ws_send_queue_messages,
            )?,
            ws_max_pending_messages: at_least_one(
                "server.ws_max_pending_messages",
                raw.ws_max_pending_messages,
            )?,
            ws_max_stall: std::time::Duration::from_millis(raw.ws_max_stall_ms),
            sensor_offline_after: std::time::Duration::from_secs_f64(raw.sensor_offline_after_s),
            snapshot_interval: std::time::Duration::from_millis(raw.snapshot_interval_ms),
            max_clock_ahead_ns: (raw.max_clock_ahead_s * 1e9) as i64,
            shutdown_grace: std::time::Duration::from_millis(raw.shutdown_grace_ms),
        })
    }
}

/// The per-vessel constant-velocity filter, validated.
#[derive(Debug, Clone)]
pub struct TrackingConfig {
    /// 1-sigma of the white-noise acceleration the filter allows, m/s^2.
    pub accel_sigma_mps2: f64,
    /// 1-sigma of each velocity component of a new track without a fitted
    /// velocity, m/s.
    pub initial_speed_sigma_mps: f64,
    /// The innovation gate's chi-square thresholds, exceeded by a consistent fix
    /// with probability `tracking.gate_false_alarm`: for a fix with a position
    /// only (2 degrees of freedom) and for one with a velocity too (4). Only the
    /// thresholds are kept, computed once here: the quantile is a bisection over
    /// the incomplete gamma function, and on every track update it cost a sixth
    /// of the engine's time.
    pub gate_chi2_position: f64,
    pub gate_chi2_with_velocity: f64,
    /// Consecutive gated-out fixes after which the track restarts from the newest.
    pub reset_after_gate_failures: u32,
    pub stale_after_ns: i64,
    pub expire_after_ns: i64,
    /// Track points kept per vessel for `/vessels/{emitter}/track`.
    pub history_points: usize,
}

impl TrackingConfig {
    pub fn validate(raw: &RawTracking) -> Result<Self, ConfigError> {
        check_positive("tracking.accel_sigma_mps2", raw.accel_sigma_mps2)?;
        check_positive(
            "tracking.initial_speed_sigma_mps",
            raw.initial_speed_sigma_mps,
        )?;
        check_positive("tracking.stale_after_s", raw.stale_after_s)?;
        check_positive("tracking.expire_after_s", raw.expire_after_s)?;
        if !(raw.gate_false_alarm > 0.0 && raw.gate_false_alarm < 0.5) {
            return Err(ConfigError::OutOfRange {
                key: "tracking.gate_false_alarm",
                requirement: "a probability in (0, 0.5)",
                value: raw.gate_false_alarm,
            });
        }
        if raw.expire_after_s < raw.stale_after_s {
            return Err(ConfigError::OutOfRange {
                key: "tracking.expire_after_s",
                requirement: "at least tracking.stale_after_s",
                value: raw.expire_after_s,
            });
        }
        Ok(Self {
            accel_sigma_mps2: raw.accel_sigma_mps2,
            initial_speed_sigma_mps: raw.initial_speed_sigma_mps,
            gate_chi2_position: chi2_upper_quantile(2, raw.gate_false_alarm),
            gate_chi2_with_velocity: chi2_upper_quantile(4, raw.gate_false_alarm),
            reset_after_gate_failures: raw.reset_after_gate_failures.max(1),
            stale_after_ns: (raw.stale_after_s * 1e9) as i64,
            expire_after_ns: (raw.expire_after_s * 1e9) as i64,
            history_points: raw.history_points,
        })
    }
}

/// Applies `BEAMFIX_SECTION__KEY=value` variables to a parsed file: the name
/// after the prefix is split at `__` into a lower-case key path, and the value is
/// read as a TOML value (`8080`, `true`, `[1, 2]`), or as a string when it is not
/// one (`0.0.0.0:8080`). Variables without `__` (such as `BEAMFIX_LOG`) are not
/// config keys and are skipped; a misspelt key is caught later as an unknown key.
pub fn apply_env_overrides(
    table: &mut toml::Table,
    vars: impl IntoIterator<Item = (String, String)>,
) -> Result<(), ConfigError> {
    for (name, value) in vars {
        let Some(rest) = name.strip_prefix(ENV_PREFIX) else {
            continue;
        };
        if !rest.contains("__") {
            continue;
        }
        let path: Vec<String> = rest.split("__").map(str::to_ascii_lowercase).collect();
        if path.iter().any(String::is_empty) {
            return Err(ConfigError::Env {
                name,
                reason: "empty key segment",
            });
        }
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.clone()));
        let (last, parents) = path.split_last().ok_or(ConfigError::Env {
            name: name.clone(),
            reason: "no key",
        })?;
        let mut node = &mut *table;
        for segment in parents {
            let entry = node
                .entry(segment.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            node = entry.as_table_mut().ok_or(ConfigError::Env {
                name: name.clone(),
                reason: "a key on its path is not a table",
            })?;
        }
        node.insert(last.clone(), parsed);
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// The recording of hits and fixes: `[recording]`, optional.

/// Top-level key of the recording section, parsed on its own like [`DAEMON_KEYS`].
pub const RECORDING_KEY: &str = "recording";

/// `[recording]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawRecording {
    pub enabled: bool,
    pub path: String,
    pub max_age_s: f64,
    pub max_size_mb: f64,
    pub commit_interval_ms: u64,
    pub queue_capacity: usize,
    pub prune_interval_s: f64,
}

impl Default for RawRecording {
    fn default() -> Self {
        Self {
            enabled: false,
            path: "beamfix-recording.sqlite".to_owned(),
            max_age_s: 604_800.0,
            max_size_mb: 1024.0,
            commit_interval_ms: 250,
            queue_capacity: 131_072,
            prune_interval_s: 60.0,
        }
    }
}

/// The recording, validated.
#[derive(Debug, Clone)]
pub struct RecordingConfig {
    pub enabled: bool,
    pub path: std::path::PathBuf,
    /// Rows older than this (by the wall clock when recorded) are deleted;
    /// `None`: kept whatever their age.
    pub max_age: Option<std::time::Duration>,
    /// Live data is kept under this size by deleting the oldest rows; `None`: no
    /// limit.
    pub max_size_bytes: Option<u64>,
    /// A batch is committed at least this often (at most 1 s, the most a kill -9
    /// may lose).
    pub commit_interval: std::time::Duration,
    /// Entries waiting for the recorder thread; more are dropped and counted.
    pub queue_capacity: usize,
    pub prune_interval: std::time::Duration,
}

impl RecordingConfig {
    pub fn validate(raw: &RawRecording) -> Result<Self, ConfigError> {
        let non_negative = |key: &'static str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(value)
            } else {
                Err(ConfigError::OutOfRange {
                    key,
                    requirement: "zero (no limit) or a positive number",
                    value,
                })
            }
        };
        let max_age_s = non_negative("recording.max_age_s", raw.max_age_s)?;
        let max_size_mb = non_negative("recording.max_size_mb", raw.max_size_mb)?;
        check_positive("recording.prune_interval_s", raw.prune_interval_s)?;
        if !(1..=1000).contains(&raw.commit_interval_ms) {
            return Err(ConfigError::OutOfRange {
                key: "recording.commit_interval_ms",
                requirement: "between 1 and 1000",
                value: raw.commit_interval_ms as f64,
            });
        }
        if raw.queue_capacity == 0 {
            return Err(ConfigError::OutOfRange {
                key: "recording.queue_capacity",
                requirement: "at least 1",
                value: 0.0,
            });
        }
        if raw.enabled && raw.path.is_empty() {
            return Err(ConfigError::OutOfRange {
                key: "recording.path",
                requirement: "a file path when recording is enabled",
                value: 0.0,
            });
        }
        Ok(Self {
            enabled: raw.enabled,
            path: raw.path.clone().into(),
            max_age: (max_age_s > 0.0).then(|| std::time::Duration::from_secs_f64(max_age_s)),
            max_size_bytes: (max_size_mb > 0.0).then_some((max_size_mb * 1_048_576.0) as u64),
            commit_interval: std::time::Duration::from_millis(raw.commit_interval_ms),
            queue_capacity: raw.queue_capacity,
            prune_interval: std::time::Duration::from_secs_f64(raw.prune_interval_s),
        })
    }
}

#[cfg(test)]
mod recording_config_tests {
    use super::*;

    #[test]
    fn recording_is_off_by_default_and_the_environment_turns_it_on() {
        assert!(
            !Config::embedded_default()
                .expect("default")
                .recording
                .enabled
        );
        let c = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            [
                ("BEAMFIX_RECORDING__ENABLED", "true"),
                ("BEAMFIX_RECORDING__PATH", "/tmp/x.sqlite"),
                ("BEAMFIX_RECORDING__MAX_AGE_S", "0"),
            ]
            .map(|(k, v)| (k.to_owned(), v.to_owned())),
        )
        .expect("valid");
        assert!(c.recording.enabled);
        assert_eq!(c.recording.path, std::path::Path::new("/tmp/x.sqlite"));
        assert_eq!(c.recording.max_age, None);
        assert_eq!(c.recording.commit_interval.as_millis(), 250);
    }

    #[test]
    fn a_commit_interval_over_a_second_is_rejected() {
        let text = format!("{EMBEDDED_DEFAULT}\n[recording]\ncommit_interval_ms = 2000\n");
        let err = Config::from_toml(&text).expect_err("invalid");
        assert!(err.to_string().contains("commit_interval_ms"), "{err}");
    }

    #[test]
    fn the_effective_toml_parses_back_to_the_same_core_config() {
        let c = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            [("BEAMFIX_SOLVER__MAX_EXCLUSIONS".to_owned(), "1".to_owned())],
        )
        .expect("valid");
        let again = Config::from_toml(&c.source_toml).expect("source parses");
        assert_eq!(again.solver.max_exclusions, 1);
        assert_eq!(again.network.ids, c.network.ids);
        assert_eq!(again.network.positions_m, c.network.positions_m);
        assert_eq!(again.network.timing_sigma_s, c.network.timing_sigma_s);
        assert_eq!(format!("{:?}", again.solver), format!("{:?}", c.solver));
        assert_eq!(format!("{:?}", again.grouping), format!("{:?}", c.grouping));
    }
}

#[cfg(test)]
mod daemon_config_tests {
    use super::*;

    fn vars(list: &[(&str, &str)]) -> Vec<(String, String)> {
        list.iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect()
    }

    #[test]
    fn a_file_without_server_table_gets_loopback_defaults() {
        let c = Config::embedded_default().expect("default");
        assert!(c.server.http_addr.ip().is_loopback());
        assert_eq!(c.server.hit_queue_capacity, 65_536);
        assert_eq!(c.tracking.history_points, 256);
    }

    #[test]
    fn environment_overrides_file_keys_and_parses_values() {
        let c = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            vars(&[
                ("BEAMFIX_SERVER__HTTP_ADDR", "0.0.0.0:18080"),
                ("BEAMFIX_SERVER__HIT_QUEUE_CAPACITY", "128"),
                ("BEAMFIX_TRACKING__STALE_AFTER_S", "3.5"),
                ("BEAMFIX_LOG", "debug"),
                ("OTHER__THING", "x"),
            ]),
        )
        .expect("valid");
        assert_eq!(c.server.http_addr.port(), 18080);
        assert_eq!(c.server.hit_queue_capacity, 128);
        assert_eq!(c.tracking.stale_after_ns, 3_500_000_000);
    }

    #[test]
    fn a_misspelt_environment_key_is_an_error() {
        let err = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            vars(&[("BEAMFIX_SERVER__HTTP_ADR", "0.0.0.0:1")]),
        )
        .expect_err("unknown key");
        assert!(err.to_string().contains("http_adr"), "{err}");
    }

    #[test]
    fn a_realtime_priority_is_off_by_default_and_above_98_is_rejected() {
        assert_eq!(
            Config::from_toml(EMBEDDED_DEFAULT)
                .expect("valid")
                .server
                .realtime_priority,
            0
        );
        let c = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            vars(&[("BEAMFIX_SERVER__REALTIME_PRIORITY", "98")]),
        )
        .expect("valid");
        assert_eq!(c.server.realtime_priority, 98);
        let err = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            vars(&[("BEAMFIX_SERVER__REALTIME_PRIORITY", "99")]),
        )
        .expect_err("out of range");
        assert!(
            err.to_string().contains("server.realtime_priority"),
            "{err}"
        );
    }

    #[test]
    fn shedding_starts_at_half_the_queue_down_to_one_window_in_4_and_out_of_range_is_rejected() {
        let c = Config::from_toml(EMBEDDED_DEFAULT).expect("valid");
        assert_eq!(
            (c.server.shed_from_queue_share, c.server.shed_max_one_in),
            (0.5, 4)
        );
        let c = Config::from_toml_with_env(
            EMBEDDED_DEFAULT,
            vars(&[
                ("BEAMFIX_SERVER__SHED_FROM_QUEUE_SHARE", "1"),
                ("BEAMFIX_SERVER__SHED_MAX_ONE_IN", "64"),
            ]),
        )
        .expect("valid");
        assert_eq!(
            (c.server.shed_from_queue_share, c.server.shed_max_one_in),
            (1.0, 64)
        );
        for (key, bad) in [
            ("SHED_MAX_ONE_IN", "0"),
            ("SHED_MAX_ONE_IN", "65"),
            ("SHED_FROM_QUEUE_SHARE", "0"),
            ("SHED_FROM_QUEUE_SHARE", "1.5"),
            ("SHED_FROM_QUEUE_SHARE", "nan"),
        ] {
            let err = Config::from_toml_with_env(
                EMBEDDED_DEFAULT,
                vars(&[(&format!("BEAMFIX_SERVER__{key}"), bad)]),
            )
            .expect_err("out of range");
            let name = format!("server.{}", key.to_lowercase());
            assert!(err.to_string().contains(&name), "{key}={bad}: {err}");
        }
    }

    #[test]
    fn a_zero_queue_capacity_is_rejected() {
        let text = format!("{EMBEDDED_DEFAULT}\n[server]\nhit_queue_capacity = 0\n");
        let err = Config::from_toml(&text).expect_err("invalid");
        assert!(err.to_string().contains("hit_queue_capacity"), "{err}");
    }
}

#[cfg(test)]
mod shipped_config_tests {
    use super::*;

    /// Field names from a struct's `Debug` text (`Name { a: 1, b: 2 }`; our values
    /// hold no ", ").
    fn field_names(debug: &str) -> Vec<String> {
        let inner = debug
            .split_once('{')
            .and_then(|(_, rest)| rest.rsplit_once('}'))
            .map_or("", |(inner, _)| inner);
        inner
            .split(", ")
            .filter_map(|f| f.split_once(':').map(|(name, _)| name.trim().to_owned()))
            .collect()
    }

    fn check_every_key(table: &toml::Table, section: &str, defaults_debug: &str) {
        let written = table[section].as_table().expect("a table");
        let names = field_names(defaults_debug);
        assert!(names.len() > 5, "{names:?}");
        for name in names {
            assert!(
                written.contains_key(&name),
                "config/beamfix.toml [{section}] lacks {name}"
            );
        }
    }

    const SHIPPED: &str = include_str!("../config/beamfix.toml");

    #[test]
    fn the_shipped_config_is_valid_and_names_every_daemon_key() {
        let c = Config::from_toml(SHIPPED).expect("config/beamfix.toml is valid");
        assert_eq!(c.network.len(), 6);
        assert_eq!(c.server.hit_queue_capacity, 65_536);
        let table: toml::Table = toml::from_str(SHIPPED).expect("TOML");
        // The file is the reference: it spells out every daemon key, with the
        // built-in default as its value.
        check_every_key(&table, "server", &format!("{:?}", RawServer::default()));
        check_every_key(&table, "tracking", &format!("{:?}", RawTracking::default()));
        check_every_key(
            &table,
            "recording",
            &format!("{:?}", RawRecording::default()),
        );
        let server: RawServer = table["server"].clone().try_into().expect("[server]");
        assert_eq!(format!("{server:?}"), format!("{:?}", RawServer::default()));
        let tracking: RawTracking = table["tracking"].clone().try_into().expect("[tracking]");
        assert_eq!(
            format!("{tracking:?}"),
            format!("{:?}", RawTracking::default())
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The embedded default with one environment override.
    fn default_with(name: &str, value: &str) -> Result<Config, ConfigError> {
        Config::from_toml_with_env(EMBEDDED_DEFAULT, [(name.to_owned(), value.to_owned())])
    }

    #[test]
    fn a_sensor_key_from_the_environment_reaches_its_sensor_despite_the_lower_case() {
        let hex = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        let c = default_with("BEAMFIX_AUTH__KEYS__R1", hex).expect("valid");
        let r1 = c.network.index_of("R1").expect("R1");
        assert!(c.auth.key(r1).is_some());
        let keyed = (0..c.network.len())
            .filter(|&i| c.auth.keys[i].is_some())
            .count();
        assert_eq!(keyed, 1);
        let err = default_with("BEAMFIX_AUTH__KEYS__R9", hex).expect_err("no such sensor");
        assert!(err.to_string().contains("r9"), "{err}");
    }

    #[test]
    fn index_of_finds_every_sensor_and_no_other_id_in_small_and_large_networks() {
        for n in [
            3,
            LINEAR_LOOKUP_MAX_SENSORS,
            LINEAR_LOOKUP_MAX_SENSORS + 1,
            40,
        ] {
            let sensors: Vec<RawSensor> = (0..n)
                .map(|i| RawSensor {
                    id: format!("R{i}"),
                    lat: 49.0 + 0.001 * i as f64,
                    lon: 8.0 + 0.002 * (i % 5) as f64,
                    timing_sigma_s: None,
                })
                .collect();
            let net = Network::new("t", &sensors, 1e-6, None).expect("valid network");
            for (i, s) in sensors.iter().enumerate() {
                assert_eq!(net.index_of(&s.id).map(SensorIndex::get), Some(i), "{n}");
            }
            for other in ["", "R", "r1", "R1 ", "R-1", &format!("R{n}")] {
                assert_eq!(net.index_of(other), None, "{n} {other:?}");
            }
        }
    }

    #[test]
    fn a_networks_geodetic_positions_are_the_exact_inverse_to_a_tenth_of_a_micrometre_near_and_exactly_far(
    ) {
        let sensors: Vec<RawSensor> = [(49.20, 8.38), (49.21, 8.39), (49.22, 8.37)]
            .iter()
            .enumerate()
            .map(|(i, &(lat, lon))| RawSensor {
                id: format!("R{i}"),
                lat,
                lon,
                timing_sigma_s: None,
            })
            .collect();
        let net = Network::new("t", &sensors, 1e-6, None).expect("valid network");
        let exact = |p: Vector2<f64>| {
            let utm = net.to_utm(p);
            net.frame.to_geodetic(utm.x, utm.y)
        };
        for (x, y) in [
            (0.0, 0.0),
            (123.4, -567.8),
            (-4_321.0, 2_109.9),
            (8_000.5, 7_999.5),
        ] {
            let p = Vector2::new(x, y);
            let ((lat, lon), (lat_x, lon_x)) = (net.to_geodetic(p).unwrap(), exact(p).unwrap());
            let apart_m = ((lat - lat_x) * 111_132.0).hypot((lon - lon_x) * 72_800.0);
            assert!(apart_m < 1e-7, "{x}, {y}: {apart_m:e} m");
        }
        // Far beyond the sensors, and out of the domain, the exact inverse answers.
        for p in [Vector2::new(60_000.0, 0.0), Vector2::new(0.0, -90_000.0)] {
            assert_eq!(net.to_geodetic(p), exact(p));
        }
        assert!(net.to_geodetic(Vector2::new(0.0, 9e6)).is_err());
    }

    #[test]
    fn engine_shards_zero_is_one_per_core_and_a_count_stands() {
        let with = |n: &str| default_with("BEAMFIX_SERVER__ENGINE_SHARDS", n);
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
        assert_eq!(
            with("0").expect("valid").server.engine_shards,
            cores.min(64)
        );
        assert_eq!(with("3").expect("valid").server.engine_shards, 3);
        let err = with("65").expect_err("out of range");
        assert!(err.to_string().contains("engine_shards"), "{err}");
    }

    #[test]
    fn the_track_gate_thresholds_are_the_chi_square_quantiles_of_its_false_alarm_rate() {
        let with = |alpha: &str| {
            default_with("BEAMFIX_TRACKING__GATE_FALSE_ALARM", alpha)
                .expect("valid")
                .tracking
        };
        // With 2 degrees of freedom the quantile is -2 ln(alpha); with 4, the
        // root of (1 + x/2) exp(-x/2) = alpha (23.5128 for 1e-4, from tables).
        let t = with("1e-4");
        assert!((t.gate_chi2_position - 18.420_681).abs() < 1e-5);
        assert!((t.gate_chi2_with_velocity - 23.512_8).abs() < 1e-3);
        let t = with("0.01");
        assert!((t.gate_chi2_position - 9.210_340).abs() < 1e-5);
        assert!((t.gate_chi2_with_velocity - 13.276_7).abs() < 1e-3);
    }

    const MINIMAL: &str = r#"
[radar]
timing_sigma_s = 1e-4

[[sensors]]
id = "A"
lat = 49.0
lon = 8.0

[[sensors]]
id = "B"
lat = 49.01
lon = 8.0

[[sensors]]
id = "C"
lat = 49.0
lon = 8.01
"#;

    #[test]
    fn a_minimal_config_validates_with_documented_defaults() {
        let c = Config::from_toml(MINIMAL).expect("valid");
        assert_eq!(c.network.len(), 3);
        assert_eq!(c.grouping.window_rotations, 2);
        assert_eq!(c.radar.rotation, Rotation::Clockwise);
        assert_eq!(c.solver.method, Method::Wls);
        // The origin is the centroid: local positions average to under a metre.
        let mean = c.network.positions_m.iter().sum::<Vector2<f64>>() / 3.0;
        assert!(mean.norm() < 1.0, "{mean}");
    }

    #[test]
    fn an_unknown_key_is_rejected() {
        let text = MINIMAL.replace(
            "timing_sigma_s = 1e-4",
            "timing_sigma_s = 1e-4\ntiming_sigma = 2",
        );
        let err = Config::from_toml(&text).expect_err("unknown key");
        assert!(err.to_string().contains("timing_sigma"), "{err}");
    }

    #[test]
    fn too_few_duplicate_or_misplaced_sensors_are_rejected() {
        let two = MINIMAL
            .rsplit_once("[[sensors]]")
            .map(|(a, _)| a)
            .unwrap_or_default();
        assert!(matches!(
            Config::from_toml(two),
            Err(ConfigError::TooFewSensors { needed: 3, got: 2 })
        ));
        let dup = MINIMAL.replace("id = \"C\"", "id = \"A\"");
        assert!(matches!(
            Config::from_toml(&dup),
            Err(ConfigError::DuplicateSensor { .. })
        ));
        let far_north = MINIMAL.replace("lat = 49.01", "lat = 89.0");
        assert!(matches!(
            Config::from_toml(&far_north),
            Err(ConfigError::SensorPosition { .. } | ConfigError::Frame(_))
        ));
        let bad_sigma = MINIMAL.replace("1e-4", "-1.0");
        assert!(matches!(
            Config::from_toml(&bad_sigma),
            Err(ConfigError::OutOfRange { .. })
        ));
    }
}

#[cfg(test)]
mod shipped_hardening_tests {
    use super::*;

    #[test]
    fn the_shipped_config_spells_out_every_limit_with_its_default() {
        const SHIPPED: &str = include_str!("../config/beamfix.toml");
        let table: toml::Table = toml::from_str(SHIPPED).expect("TOML");
        for key in HARDENING_KEYS {
            assert!(table.contains_key(key), "config/beamfix.toml lacks [{key}]");
        }
        let limits: crate::admission::RawLimits =
            table["limits"].clone().try_into().expect("[limits]");
        assert_eq!(
            format!("{limits:?}"),
            format!("{:?}", crate::admission::RawLimits::default())
        );
        let written = table["limits"].as_table().expect("table").len();
        let fields = format!("{limits:?}").matches(": ").count();
        assert_eq!(written, fields, "every [limits] key is written out");
        let c = Config::from_toml(SHIPPED).expect("valid");
        assert!(!c.auth.allow_unauthenticated);
        assert!(c.api.read_is_open() && c.api.admin_tokens.is_empty());
    }
}
