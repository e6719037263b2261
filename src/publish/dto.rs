//! The JSON the daemon publishes beyond the core's records: track, vessel, sensor,
//! snapshot and stream-control messages, and their GeoJSON forms. A fix is always
//! the core's [`FixRecord`], extended only by optional fields.

use std::sync::Arc;

use nalgebra::Vector2;
use serde::Serialize;
use serde_json::{json, Value};

use crate::config::Config;
use crate::engine::{Snapshot, TrackSnapshot, VesselSnapshot};
use crate::pipeline::Fix;
use crate::records::{
    push_f64, push_int, push_own_label, push_record_head, push_str_contents, EllipseRecord,
    FixRecord, NoFixRecord,
};
use crate::sensor_status::SensorView;
use crate::tracker::Estimate;

use super::subscription::Filter;

/// A `fix` message on the stream: the fix record plus the optional
/// `last_hit_t_ns`, the time of the hit whose arrival completed the window (so a
/// client can measure hit-to-fix latency).
#[derive(Debug, Serialize)]
pub struct StreamFixRecord<'a> {
    #[serde(flatten)]
    pub fix: FixRecord<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_hit_t_ns: Option<i64>,
}

/// A `track` message: the filtered state of one vessel.
#[derive(Debug, Serialize)]
pub struct TrackRecord<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub emitter: &'a str,
    /// Data time of the estimate, ns since the epoch.
    pub t_ns: i64,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub utm_zone: &'a str,
    pub easting_m: f64,
    pub northing_m: f64,
    pub sog_mps: f64,
    pub sog_sigma_mps: f64,
    pub cog_deg: f64,
    /// Absent when the speed is not significantly above zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cog_sigma_deg: Option<f64>,
    pub velocity_east_mps: f64,
    pub velocity_north_mps: f64,
    pub drms_m: f64,
    pub ellipse95: EllipseRecord,
    /// Fixes used since the track (re)started.
    pub updates: u64,
    /// Process time since the last update, seconds.
    pub age_s: f64,
    pub stale: bool,
    /// What the latest fix did: `started`, `updated` or `restarted`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update: Option<&'static str>,
}

impl TrackRecord<'_> {
    /// The record as JSON: the same bytes as `serde_json::to_string` (tested),
    /// written field by field, as `FixRecord::write_line` is: the engine writes
    /// one for every fix that moves a track, for the stream.
    pub fn write_json(&self, out: &mut Vec<u8>) {
        // A number field: its key as written (comma and colon included), then
        // the value; `null` for an absent one, as serde_json writes `None`.
        let num = |out: &mut Vec<u8>, key: &[u8], v: Option<f64>| {
            out.extend_from_slice(key);
            match v {
                Some(v) => push_f64(out, v),
                None => out.extend_from_slice(b"null"),
            }
        };
        push_record_head(out, self.kind, self.emitter, self.t_ns);
        num(out, br#","lat":"#, self.lat);
        num(out, br#","lon":"#, self.lon);
        out.extend_from_slice(br#","utm_zone":""#);
        push_str_contents(out, self.utm_zone);
        out.push(b'"');
        for (key, v) in [
            (br#","easting_m":"#.as_slice(), self.easting_m),
            (br#","northing_m":"#, self.northing_m),
            (br#","sog_mps":"#, self.sog_mps),
            (br#","sog_sigma_mps":"#, self.sog_sigma_mps),
            (br#","cog_deg":"#, self.cog_deg),
        ] {
            num(out, key, Some(v));
        }
        if self.cog_sigma_deg.is_some() {
            num(out, br#","cog_sigma_deg":"#, self.cog_sigma_deg);
        }
        let e = &self.ellipse95;
        for (key, v) in [
            (
                br#","velocity_east_mps":"#.as_slice(),
                self.velocity_east_mps,
            ),
            (br#","velocity_north_mps":"#, self.velocity_north_mps),
            (br#","drms_m":"#, self.drms_m),
            (br#","ellipse95":{"semi_major_m":"#, e.semi_major_m),
            (br#","semi_minor_m":"#, e.semi_minor_m),
            (br#","orientation_deg":"#, e.orientation_deg),
        ] {
            num(out, key, Some(v));
        }
        out.extend_from_slice(br#"},"updates":"#);
        push_int(out, self.updates);
        num(out, br#","age_s":"#, Some(self.age_s));
        out.extend_from_slice(if self.stale {
            br#","stale":true"#.as_slice()
        } else {
            br#","stale":false"#.as_slice()
        });
        if let Some(update) = self.update {
            out.extend_from_slice(br#","update":""#);
            push_own_label(out, update);
            out.push(b'"');
        }
        out.push(b'}');
    }
}

/// One vessel in REST answers and snapshots.
#[derive(Debug, Serialize)]
pub struct VesselRecord<'a> {
    pub emitter: &'a str,
    pub fixes: u64,
    pub nofixes: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub track: Option<TrackRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fix: Option<FixRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_nofix: Option<NoFixRecord<'a>>,
}

/// One sensor in REST answers.
#[derive(Debug, Serialize)]
pub struct SensorRecord<'a> {
    pub id: &'a str,
    pub lat: f64,
    pub lon: f64,
    pub online: bool,
    pub hits_total: u64,
    pub rate_hz: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_hit_age_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_hit_t_ns: Option<i64>,
    /// The sensor's UTM position, as tracks and fixes give theirs.
    pub utm_zone: &'a str,
    pub easting_m: f64,
    pub northing_m: f64,
    /// `healthy`, or `excluded` when the integrity monitor leaves its hits out.
    pub health: &'static str,
    /// Why it is excluded (a fixed label), when it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub health_reason: Option<&'static str>,
    /// Weighted share of its recent hits the solver's integrity test excluded, 0..1.
    pub health_score: f64,
    /// Times the monitor has excluded it.
    pub exclusions: u64,
}

/// One point of a vessel's recent track.
#[derive(Debug, Serialize)]
pub struct TrackPointRecord {
    pub t_ns: i64,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub drms_m: f64,
    pub sog_mps: f64,
    pub cog_deg: f64,
}

/// Builds the published views; holds what every view needs (the network).
#[derive(Debug, Clone)]
pub struct Views {
    config: Arc<Config>,
    utm_zone: Arc<str>,
    /// Rendered live coverage maps, by online set.
    coverage: Arc<super::coverage::CoverageCache>,
}

const NS_PER_S: f64 = 1e9;

impl Views {
    #[must_use]
    pub fn new(config: Arc<Config>) -> Self {
        let centre_lat = config
            .network
            .to_geodetic(Vector2::zeros())
            .map_or(0.0, |(lat, _)| lat);
        let utm_zone = Arc::from(config.network.frame.zone_label(centre_lat));
        Self {
            config,
            utm_zone,
            coverage: Arc::default(),
        }
    }

    /// The live coverage maps rendered so far.
    #[must_use]
    pub fn coverage(&self) -> &super::coverage::CoverageCache {
        &self.coverage
    }

    #[must_use]
    pub fn config(&self) -> &Arc<Config> {
        &self.config
    }

    /// The UTM zone label of every `easting_m`/`northing_m` published.
    #[must_use]
    pub fn utm_zone(&self) -> &str {
        &self.utm_zone
    }

    /// (lat, lon) degrees of a local plane position, if it has one.
    #[must_use]
    pub fn geodetic(&self, local_m: Vector2<f64>) -> Option<(f64, f64)> {
        self.config.network.to_geodetic(local_m).ok()
    }

    /// The stream's `fix` message.
    #[must_use]
    pub fn fix_message(&self, fix: &Fix, last_hit_t_ns: i64) -> String {
        // Written field by field, as `locate` writes its lines: one per fix
        // goes to every client. The bytes are `StreamFixRecord`'s (tested).
        let mut out = Vec::with_capacity(640);
        FixRecord::new(fix, &self.config.network).write_stream_message(last_hit_t_ns, &mut out);
        written_text(out)
    }

    /// The stream's `nofix` message.
    #[must_use]
    pub fn nofix_message(&self, nofix: &crate::pipeline::NoFix) -> String {
        to_json(&NoFixRecord::new(nofix, &self.config.network))
    }

    /// The stream's `expired` message: a track was removed (a tombstone).
    #[must_use]
    pub fn expired_message(emitter: &str) -> String {
        to_json(&json!({"type": "expired", "emitter": emitter}))
    }

    /// The stream's `missed` marker.
    #[must_use]
    pub fn missed_message(count: u64, reason: &str) -> String {
        to_json(&json!({"type": "missed", "count": count, "reason": reason}))
    }

    /// The stream's `error` message (a bad client message; the stream goes on).
    #[must_use]
    pub fn error_message(message: &str) -> String {
        to_json(&json!({"type": "error", "message": message}))
    }

    /// A track record. `age_ns` is process time since the last update.
    #[must_use]
    pub fn track_record<'a>(
        &'a self,
        emitter: &'a str,
        estimate: &Estimate,
        updates: u64,
        age_ns: i64,
        update: Option<&'static str>,
    ) -> TrackRecord<'a> {
        let ll = self.geodetic(estimate.position_m());
        self.track_record_at(emitter, estimate, ll, updates, age_ns, update)
    }

    /// The stream's `track` message of a track just updated (age zero), at
    /// `lat_lon_deg`, the estimate's position as [`Views::geodetic`] gives it
    /// (the engine has it already, for the subscribers' bounding boxes).
    #[must_use]
    pub fn track_message(
        &self,
        emitter: &str,
        estimate: &Estimate,
        lat_lon_deg: Option<(f64, f64)>,
        updates: u64,
        update: &'static str,
    ) -> String {
        let mut out = Vec::with_capacity(512);
        self.track_record_at(emitter, estimate, lat_lon_deg, updates, 0, Some(update))
            .write_json(&mut out);
        written_text(out)
    }

    /// [`Views::track_record`] with the position's latitude and longitude given.
    fn track_record_at<'a>(
        &'a self,
        emitter: &'a str,
        estimate: &Estimate,
        ll: Option<(f64, f64)>,
        updates: u64,
        age_ns: i64,
        update: Option<&'static str>,
    ) -> TrackRecord<'a> {
        let position = estimate.position_m();
        let utm = self.config.network.to_utm(position);
        let e = estimate.ellipse95();
        let v = estimate.velocity_mps();
        TrackRecord {
            kind: "track",
            emitter,
            t_ns: estimate.t_ns,
            lat: ll.map(|p| p.0),
            lon: ll.map(|p| p.1),
            utm_zone: &self.utm_zone,
            easting_m: utm.x,
            northing_m: utm.y,
            sog_mps: estimate.sog_mps(),
            sog_sigma_mps: estimate.sog_sigma_mps(),
            cog_deg: estimate.cog_deg(),
            cog_sigma_deg: estimate.cog_sigma_deg(),
            velocity_east_mps: v.x,
            velocity_north_mps: v.y,
            drms_m: estimate.drms_m(),
            ellipse95: EllipseRecord {
                semi_major_m: e.semi_major_m,
                semi_minor_m: e.semi_minor_m,
                orientation_deg: e.orientation_deg,
            },
            updates,
            age_s: age_ns.max(0) as f64 / NS_PER_S,
            stale: age_ns > self.config.tracking.stale_after_ns,
            update,
        }
    }

    fn snapshot_track<'a>(
        &'a self,
        emitter: &'a str,
        t: &TrackSnapshot,
        now_ns: i64,
    ) -> TrackRecord<'a> {
        self.track_record(
            emitter,
            &t.estimate,
            t.updates,
            now_ns.saturating_sub(t.updated_at_ns),
            None,
        )
    }

    /// A vessel record at process time `now_ns`.
    #[must_use]
    pub fn vessel_record<'a>(&'a self, v: &'a VesselSnapshot, now_ns: i64) -> VesselRecord<'a> {
        let emitter = v.emitter.as_str();
        VesselRecord {
            emitter,
            fixes: v.fixes,
            nofixes: v.nofixes,
            track: v
                .track
                .as_ref()
                .map(|t| self.snapshot_track(emitter, t, now_ns)),
            fix: v
                .last_fix
                .as_deref()
                .map(|f| FixRecord::new(f, &self.config.network)),
            last_nofix: v
                .last_nofix
                .as_deref()
                .map(|n| NoFixRecord::new(n, &self.config.network)),
        }
    }

    /// The best known position of a vessel: its track, else its last fix.
    #[must_use]
    pub fn vessel_position(&self, v: &VesselSnapshot) -> Option<(f64, f64)> {
        match (&v.track, &v.last_fix) {
            (Some(t), _) => self.geodetic(t.estimate.position_m()),
            (None, Some(f)) => Some((f.lat_deg, f.lon_deg)),
            (None, None) => None,
        }
    }

    /// The stream's `snapshot` message: every vessel the filter passes.
    #[must_use]
    pub fn snapshot_message(&self, snap: &Snapshot, filter: &Filter, now_ns: i64) -> String {
        let vessels: Vec<VesselRecord<'_>> = snap
            .vessels_by_emitter(|v| filter.matches(v.emitter.as_str(), self.vessel_position(v)))
            .into_iter()
            .map(|v| self.vessel_record(v, now_ns))
            .collect();
        to_json(&json!({"type": "snapshot", "vessels": vessels}))
    }

    /// Every sensor at process time `now_ns`.
    #[must_use]
    pub fn sensor_records<'a>(&'a self, sensors: &[SensorView]) -> Vec<SensorRecord<'a>> {
        let net = &self.config.network;
        sensors
            .iter()
            .map(|s| {
                let (lat, lon) = net.lat_lon_deg[s.sensor.get()];
                let utm = net.to_utm(net.position(s.sensor));
                SensorRecord {
                    id: net.id(s.sensor),
                    lat,
                    lon,
                    online: s.online,
                    hits_total: s.hits_total,
                    rate_hz: s.rate_hz,
                    last_hit_age_s: s.last_received_age_ns.map(|a| a as f64 / NS_PER_S),
                    last_hit_t_ns: s.last_hit_t_ns,
                    utm_zone: &self.utm_zone,
                    easting_m: utm.x,
                    northing_m: utm.y,
                    health: s.health.state.as_str(),
                    health_reason: s.health.reason(),
                    health_score: s.health.score,
                    exclusions: s.health.exclusions,
                }
            })
            .collect()
    }

    /// A vessel's recent track points, oldest first.
    #[must_use]
    pub fn track_points(&self, t: &TrackSnapshot) -> Vec<TrackPointRecord> {
        t.history
            .iter()
            .map(|p| {
                let ll = self.geodetic(p.position_m);
                TrackPointRecord {
                    t_ns: p.t_ns,
                    lat: ll.map(|x| x.0),
                    lon: ll.map(|x| x.1),
                    drms_m: p.drms_m,
                    sog_mps: p.sog_mps,
                    cog_deg: p.cog_deg,
                }
            })
            .collect()
    }

    /// GeoJSON: each vessel a Point at its best position with its record as
    /// properties, and its 95 % ellipse as a Polygon.
    #[must_use]
    pub fn vessels_geojson(&self, vessels: &[&VesselSnapshot], now_ns: i64) -> Value {
        let mut features = Vec::new();
        for v in vessels {
            let Some((lat, lon)) = self.vessel_position(v) else {
                continue;
            };
            let record = self.vessel_record(v, now_ns);
            features.push(json!({
                "type": "Feature",
                "id": v.emitter.as_str(),
                "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": record,
            }));
            if let Some(ring) = self.ellipse_ring(v) {
                features.push(json!({
                    "type": "Feature",
                    "id": format!("{}#ellipse95", v.emitter.as_str()),
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                    "properties": {"emitter": v.emitter.as_str(), "kind": "ellipse95"},
                }));
            }
        }
        json!({"type": "FeatureCollection", "features": features})
    }

    /// The 95 % ellipse of a vessel's track (or last fix) as a closed ring of
    /// `[lon, lat]` points.
    fn ellipse_ring(&self, v: &VesselSnapshot) -> Option<Vec<[f64; 2]>> {
        let (centre, cov) = match (&v.track, &v.last_fix) {
            (Some(t), _) => (t.estimate.position_m(), t.estimate.position_cov_m2()),
            (None, Some(f)) => (f.solution.position_m, f.solution.covariance_m2),
            (None, None) => return None,
        };
        let e = crate::solver::ellipse95(&cov);
        // Orientation is a bearing (clockwise from north) of the major axis.
        let theta = e.orientation_deg.to_radians();
        let major = Vector2::new(theta.sin(), theta.cos());
        let minor = Vector2::new(major.y, -major.x);
        const POINTS: usize = 32;
        let mut ring = Vec::with_capacity(POINTS + 1);
        for k in 0..=POINTS {
            let a = std::f64::consts::TAU * (k % POINTS) as f64 / POINTS as f64;
            let p = centre + major * e.semi_major_m * a.cos() + minor * e.semi_minor_m * a.sin();
            let (lat, lon) = self.geodetic(p)?;
            ring.push([lon, lat]);
        }
        Some(ring)
    }

    /// GeoJSON: a vessel's recent track as a LineString, with the times of its
    /// points.
    #[must_use]
    pub fn track_geojson(&self, emitter: &str, t: &TrackSnapshot) -> Value {
        let points = self.track_points(t);
        let coordinates: Vec<[f64; 2]> = points
            .iter()
            .filter_map(|p| Some([p.lon?, p.lat?]))
            .collect();
        let times: Vec<i64> = points.iter().map(|p| p.t_ns).collect();
        json!({
            "type": "Feature",
            "id": emitter,
            "geometry": {"type": "LineString", "coordinates": coordinates},
            "properties": {"emitter": emitter, "t_ns": times},
        })
    }

    /// GeoJSON: each sensor a Point with its status as properties.
    #[must_use]
    pub fn sensors_geojson(&self, sensors: &[SensorView]) -> Value {
        let features: Vec<Value> = self
            .sensor_records(sensors)
            .into_iter()
            .map(|s| {
                json!({
                    "type": "Feature",
                    "id": s.id,
                    "geometry": {"type": "Point", "coordinates": [s.lon, s.lat]},
                    "properties": s,
                })
            })
            .collect();
        json!({"type": "FeatureCollection", "features": features})
    }
}

/// A message written by hand as bytes, as text. Only valid UTF-8 goes in
/// (strings and ASCII numbers), so the lossy branch is never taken.
fn written_text(bytes: Vec<u8>) -> String {
    String::from_utf8(bytes).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
}

/// Serialises a record; our records hold only strings and numbers, so this cannot
/// fail, but a failure would be reported in-band rather than panic.
fn to_json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value)
        .unwrap_or_else(|e| format!(r#"{{"type":"error","message":"serialisation: {e}"}}"#))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(x: f64, emitter: &str) -> TrackRecord<'_> {
        TrackRecord {
            kind: "track",
            emitter,
            t_ns: 1_696_328_102_123_456_789,
            lat: Some(49.2 + x),
            lon: Some(8.4 - x),
            utm_zone: "32U",
            easting_m: 455_374.255_269_741_9 * x,
            northing_m: 5_451_870.959_372_876,
            sog_mps: x,
            sog_sigma_mps: x / 7.0,
            cog_deg: 359.999_999_9 * x,
            cog_sigma_deg: Some(x / 3.0),
            velocity_east_mps: -x,
            velocity_north_mps: x * 1e-300,
            drms_m: 0.1 + x,
            ellipse95: EllipseRecord {
                semi_major_m: 0.3,
                semi_minor_m: 0.1 * x,
                orientation_deg: 179.9,
            },
            updates: u64::MAX,
            age_s: 0.0,
            stale: false,
            update: Some("updated"),
        }
    }

    #[test]
    fn the_stream_track_message_is_the_rest_track_record_of_the_same_estimate() {
        let views = Views::new(Arc::new(Config::embedded_default().expect("config")));
        let estimate = Estimate {
            t_ns: 1_765_620_000_123_456_789,
            state: nalgebra::Vector4::new(123.456_789, -654.321_987, 2.345_678, -1.234_567),
            covariance: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(
                0.04, 0.09, 0.01, 0.02,
            )),
        };
        let ll = views.geodetic(estimate.position_m());
        assert!(ll.is_some());
        let message = views.track_message("E-244690000", &estimate, ll, 41, "updated");
        let record = views.track_record("E-244690000", &estimate, 41, 0, Some("updated"));
        assert_eq!(message, serde_json::to_string(&record).expect("serialises"));
    }

    #[test]
    fn a_track_message_is_written_as_serde_json_writes_it() {
        let mut records = vec![
            track(1.0, "E-244690000"),
            track(0.123_456_789, "E-\"odd\"\\\n"),
        ];
        let mut none = track(-2.5, "E-1");
        none.lat = None;
        none.lon = None;
        none.cog_sigma_deg = None;
        none.update = None;
        none.stale = true;
        none.age_s = 12.5;
        none.updates = 0;
        records.push(none);
        let mut not_finite = track(f64::NAN, "");
        not_finite.easting_m = f64::INFINITY;
        not_finite.lat = Some(f64::NEG_INFINITY);
        records.push(not_finite);
        for rec in &records {
            let mut manual = Vec::new();
            rec.write_json(&mut manual);
            assert_eq!(
                String::from_utf8_lossy(&manual),
                serde_json::to_string(rec).expect("serialises")
            );
        }
    }
}
