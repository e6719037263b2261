//! The JSON records beamfix writes: `fix`, `nofix` and `truth` lines, and the hit
//! line the simulator sends. The only place output serialisation lives; the field
//! set is the documented format of `docs/protocol.md`, extended only by optional
//! fields.

use serde::Serialize;

use crate::config::Network;
use crate::model::Hit;
use crate::pipeline::{Fix, NoFix};
use crate::sim::Truth;
use crate::solver::geometry::bearing;

#[derive(Debug, Serialize)]
pub struct EllipseRecord {
    pub semi_major_m: f64,
    pub semi_minor_m: f64,
    pub orientation_deg: f64,
}

#[derive(Debug, Serialize)]
pub struct ExcludedRecord<'a> {
    pub sensor: &'a str,
    pub t_ns: i64,
    /// `sensor_excluded` when the hit was left out because the integrity monitor
    /// had excluded its sensor; absent when the window's own test excluded it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<&'static str>,
}

/// [`ExcludedRecord::reason`] of a hit whose sensor the integrity monitor excluded.
pub const EXCLUDED_BY_SENSOR_HEALTH: &str = "sensor_excluded";

/// A `fix` line.
#[derive(Debug, Serialize)]
pub struct FixRecord<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub emitter: &'a str,
    pub t_ns: i64,
    pub lat: f64,
    pub lon: f64,
    pub utm_zone: &'a str,
    pub easting_m: f64,
    pub northing_m: f64,
    pub drms_m: f64,
    pub ellipse95: EllipseRecord,
    pub sensors: Vec<&'a str>,
    pub method: &'static str,
    /// Motion assumed over the window: `static`, `constant_velocity` or `snapshot`.
    pub motion: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sog_mps: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cog_deg: Option<f64>,
    /// Rate of turn, degrees per second, clockwise positive, when the fit modelled one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rot_deg_s: Option<f64>,
    pub period_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period_sigma_s: Option<f64>,
    pub hdop: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chi2: Option<f64>,
    pub dof: u32,
    pub hits: usize,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub excluded: Vec<ExcludedRecord<'a>>,
}

/// Appends a JSON value with serde_json's own formatting, so that the hand-written
/// writers below produce the same bytes as `serde_json::to_writer`.
fn value<T: Serialize + ?Sized>(out: &mut Vec<u8>, v: &T) {
    // Writing to a Vec cannot fail, and these types always serialise.
    let _ = serde_json::to_writer(&mut *out, v);
}

impl FixRecord<'_> {
    /// Appends the record as one JSON line (with its newline): the same bytes as
    /// `serde_json::to_writer` (tested), written field by field because `locate`
    /// writes one per hit and the generic path spends most of its time escaping
    /// the constant field names.
    pub fn write_line(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(b"{\"type\":");
        value(out, self.kind);
        out.extend_from_slice(b",\"emitter\":");
        value(out, self.emitter);
        out.extend_from_slice(b",\"t_ns\":");
        value(out, &self.t_ns);
        out.extend_from_slice(b",\"lat\":");
        value(out, &self.lat);
        out.extend_from_slice(b",\"lon\":");
        value(out, &self.lon);
        out.extend_from_slice(b",\"utm_zone\":");
        value(out, self.utm_zone);
        out.extend_from_slice(b",\"easting_m\":");
        value(out, &self.easting_m);
        out.extend_from_slice(b",\"northing_m\":");
        value(out, &self.northing_m);
        out.extend_from_slice(b",\"drms_m\":");
        value(out, &self.drms_m);
        out.extend_from_slice(b",\"ellipse95\":{\"semi_major_m\":");
        value(out, &self.ellipse95.semi_major_m);
        out.extend_from_slice(b",\"semi_minor_m\":");
        value(out, &self.ellipse95.semi_minor_m);
        out.extend_from_slice(b",\"orientation_deg\":");
        value(out, &self.ellipse95.orientation_deg);
        out.extend_from_slice(b"},\"sensors\":[");
        for (i, s) in self.sensors.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            value(out, *s);
        }
        out.extend_from_slice(b"],\"method\":");
        value(out, self.method);
        out.extend_from_slice(b",\"motion\":");
        value(out, self.motion);
        if let Some(v) = self.sog_mps {
            out.extend_from_slice(b",\"sog_mps\":");
            value(out, &v);
        }
        if let Some(v) = self.cog_deg {
            out.extend_from_slice(b",\"cog_deg\":");
            value(out, &v);
        }
        if let Some(v) = self.rot_deg_s {
            out.extend_from_slice(b",\"rot_deg_s\":");
            value(out, &v);
        }
        out.extend_from_slice(b",\"period_s\":");
        value(out, &self.period_s);
        if let Some(v) = self.period_sigma_s {
            out.extend_from_slice(b",\"period_sigma_s\":");
            value(out, &v);
        }
        out.extend_from_slice(b",\"hdop\":");
        value(out, &self.hdop);
        if let Some(v) = self.chi2 {
            out.extend_from_slice(b",\"chi2\":");
            value(out, &v);
        }
        out.extend_from_slice(b",\"dof\":");
        value(out, &self.dof);
        out.extend_from_slice(b",\"hits\":");
        value(out, &self.hits);
        if !self.excluded.is_empty() {
            out.extend_from_slice(b",\"excluded\":");
            value(out, &self.excluded);
        }
        out.extend_from_slice(b"}\n");
    }
}

impl<'a> FixRecord<'a> {
    #[must_use]
    pub fn new(fix: &'a Fix, net: &'a Network) -> Self {
        let s = &fix.solution;
        let e = s.ellipse95();
        let (sog, cog) = match s.velocity {
            Some((v, _)) => (
                Some(v.norm()),
                Some(
                    bearing(nalgebra::Vector2::zeros(), v)
                        .to_degrees()
                        .rem_euclid(360.0),
                ),
            ),
            None => (None, None),
        };
        Self {
            kind: "fix",
            emitter: fix.emitter.as_str(),
            t_ns: fix.t_ns,
            lat: fix.lat_deg,
            lon: fix.lon_deg,
            utm_zone: &fix.utm_zone,
            easting_m: fix.easting_m,
            northing_m: fix.northing_m,
            drms_m: s.drms_m(),
            ellipse95: EllipseRecord {
                semi_major_m: e.semi_major_m,
                semi_minor_m: e.semi_minor_m,
                orientation_deg: e.orientation_deg,
            },
            sensors: fix.sensors.iter().map(|&i| net.id(i)).collect(),
            method: s.method.as_str(),
            motion: s.motion.as_str(),
            sog_mps: sog,
            cog_deg: cog,
            rot_deg_s: s.turn_rate_rad_s.map(f64::to_degrees),
            period_s: s.period_s,
            period_sigma_s: s.period_sigma_s,
            hdop: s.hdop,
            chi2: s.chi2,
            dof: s.dof,
            hits: fix.hits_used,
            excluded: fix
                .excluded
                .iter()
                .map(|h| ExcludedRecord {
                    sensor: net.id(h.sensor),
                    t_ns: h.t_ns,
                    reason: fix
                        .excluded_sensors
                        .contains(&h.sensor)
                        .then_some(EXCLUDED_BY_SENSOR_HEALTH),
                })
                .collect(),
        }
    }
}

/// A `nofix` line: a window that held enough sensors but gave no position.
#[derive(Debug, Serialize)]
pub struct NoFixRecord<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub emitter: &'a str,
    pub t_ns: i64,
    /// Fixed label: `degenerate_geometry`, `drms_over_limit`, `integrity_failure`,
    /// `no_convergence` or `too_few_sensors`.
    pub reason: &'static str,
    pub detail: String,
    pub sensors: Vec<&'a str>,
}

impl<'a> NoFixRecord<'a> {
    #[must_use]
    pub fn new(n: &'a NoFix, net: &'a Network) -> Self {
        Self {
            kind: "nofix",
            emitter: n.emitter.as_str(),
            t_ns: n.t_ns,
            reason: n.error.reason(),
            detail: n.error.to_string(),
            sensors: n.sensors.iter().map(|&i| net.id(i)).collect(),
        }
    }
}

/// A `truth` line from the simulator.
#[derive(Debug, Serialize)]
pub struct TruthRecord<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub emitter: &'a str,
    /// The sensor the beam pointed at.
    pub sensor: &'a str,
    /// Beam-pointing instant, ns since the epoch.
    pub t_ns: i64,
    pub lat: f64,
    pub lon: f64,
    pub easting_m: f64,
    pub northing_m: f64,
    pub heading_deg: f64,
    pub sog_mps: f64,
    pub cog_deg: f64,
    pub rot_deg_s: f64,
}

impl<'a> TruthRecord<'a> {
    #[must_use]
    pub fn new(t: &'a Truth, net: &'a Network) -> Self {
        let st = &t.state;
        let (lat, lon) = net
            .to_geodetic(st.position_m)
            .unwrap_or((f64::NAN, f64::NAN));
        let utm = net.to_utm(st.position_m);
        Self {
            kind: "truth",
            emitter: t.emitter.as_str(),
            sensor: net.id(t.sensor),
            t_ns: t.t_ns,
            lat,
            lon,
            easting_m: utm.x,
            northing_m: utm.y,
            heading_deg: st.heading_rad.to_degrees().rem_euclid(360.0),
            sog_mps: st.velocity_mps.norm(),
            cog_deg: bearing(nalgebra::Vector2::zeros(), st.velocity_mps)
                .to_degrees()
                .rem_euclid(360.0),
            rot_deg_s: st.turn_rate_rad_s.to_degrees(),
        }
    }
}

/// A hit line, as sensors send it.
#[derive(Debug, Serialize)]
pub struct HitRecord<'a> {
    pub sensor: &'a str,
    pub emitter: &'a str,
    pub t_ns: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rssi_dbm: Option<f32>,
}

impl<'a> HitRecord<'a> {
    #[must_use]
    pub fn new(h: &'a Hit, net: &'a Network) -> Self {
        Self {
            sensor: net.id(h.sensor),
            emitter: h.emitter.as_str(),
            t_ns: h.t_ns,
            seq: h.seq,
            rssi_dbm: h.rssi_dbm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::pipeline::{Output, Pipeline};
    use crate::sim::Scenario;

    #[test]
    fn the_hand_written_fix_line_is_byte_identical_to_serde() {
        let sc = Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).expect("scenario");
        let config: Config = sc.config.clone();
        let mut pipeline = Pipeline::new(config.clone(), config.solver.method);
        let mut checked = 0;
        for h in sc.run().hits.iter().take(3000) {
            if let Ok(Output::Fix(fix)) = pipeline.push(h) {
                let rec = FixRecord::new(&fix, &config.network);
                let mut manual = Vec::new();
                rec.write_line(&mut manual);
                let mut generic = serde_json::to_vec(&rec).expect("serialises");
                generic.push(b'\n');
                assert_eq!(
                    String::from_utf8_lossy(&manual),
                    String::from_utf8_lossy(&generic)
                );
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked}");
    }
}
