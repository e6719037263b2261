//! The JSON records beamfix writes: `fix`, `nofix` and `truth` lines, and the hit
//! line the simulator sends. The only place output serialisation lives; the field
//! set is the documented format of `docs/protocol.md`, extended only by optional
//! fields.

use std::fmt;

use serde::{Serialize, Serializer};

use crate::config::Network;
use crate::model::{Hit, SensorIndex};
use crate::pipeline::{Fix, NoFix};
use crate::sim::Truth;
use crate::solver::geometry::bearing;

#[derive(Debug, Clone, Serialize)]
pub struct EllipseRecord {
    pub semi_major_m: f64,
    pub semi_minor_m: f64,
    pub orientation_deg: f64,
}

#[derive(Debug, Clone, Serialize)]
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
#[derive(Debug, Clone, Serialize)]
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
    pub sensors: SensorIds<'a>,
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

/// Sensor ids as JSON strings, quotes and escapes included, in the order of
/// the ids they were made from (a network's, [`Network::ids_json`]): the fix
/// line lists a window's sensors by id, and copying these costs less than
/// checking each id for what JSON escapes, line after line.
#[derive(Debug, Clone, Default)]
pub struct JsonIds(Vec<Box<[u8]>>);

impl JsonIds {
    #[must_use]
    pub fn of(ids: &[String]) -> Self {
        Self(
            ids.iter()
                .map(|id| json_string(id).into_boxed_slice())
                .collect(),
        )
    }
}

/// The ids of a fix's sensors, in the fix's order; serialises as a JSON array of
/// strings without collecting them.
#[derive(Clone, Copy)]
pub struct SensorIds<'a> {
    indices: &'a [SensorIndex],
    ids: &'a [String],
    /// `ids` as JSON strings.
    quoted: &'a JsonIds,
}

impl<'a> SensorIds<'a> {
    /// The ids in `ids` (a network's sensor ids, and `quoted`, the same as JSON
    /// strings) of `indices`.
    #[must_use]
    pub fn new(indices: &'a [SensorIndex], ids: &'a [String], quoted: &'a JsonIds) -> Self {
        debug_assert_eq!(ids.len(), quoted.0.len());
        Self {
            indices,
            ids,
            quoted,
        }
    }

    pub fn iter(&self) -> impl ExactSizeIterator<Item = &'a str> + 'a {
        let ids = self.ids;
        self.indices.iter().map(move |i| ids[i.get()].as_str())
    }

    /// Appends the ids as a JSON array, the same bytes as serde_json's.
    fn write_json(&self, out: &mut Vec<u8>) {
        out.push(b'[');
        for (n, i) in self.indices.iter().enumerate() {
            if n > 0 {
                out.push(b',');
            }
            out.extend_from_slice(&self.quoted.0[i.get()]);
        }
        out.push(b']');
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

impl fmt::Debug for SensorIds<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Serialize for SensorIds<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.iter())
    }
}

/// Whether `bytes` holds a byte JSON escapes: `"`, `\` or one below 0x20.
fn needs_escape(bytes: &[u8]) -> bool {
    bytes.iter().any(|&b| b < 0x20 || b == b'"' || b == b'\\')
}

/// `s` as a JSON string, with its quotes, escaped as serde_json escapes it.
pub(crate) fn json_string(s: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(s.len() + 2);
    out.push(b'"');
    push_str_contents(&mut out, s);
    out.push(b'"');
    out
}

/// Appends the contents of `s` as a JSON string, without its quotes, with
/// serde_json's escaping: copied as it is when it holds nothing JSON escapes,
/// else written by serde_json and the quotes it adds taken off.
pub(crate) fn push_str_contents(out: &mut Vec<u8>, s: &str) {
    if !needs_escape(s.as_bytes()) {
        out.extend_from_slice(s.as_bytes());
        return;
    }
    let start = out.len();
    // Writing to a Vec cannot fail, and a str always serialises.
    let _ = serde_json::to_writer(&mut *out, s);
    out.pop();
    out.remove(start);
}

/// Appends one of beamfix's own labels (the `&'static str` fields: a record
/// type, method, motion or reason, of letters and `_`), which JSON never
/// escapes, without the check [`push_str_contents`] makes for text from outside.
pub(crate) fn push_own_label(out: &mut Vec<u8>, label: &'static str) {
    debug_assert!(!needs_escape(label.as_bytes()), "{label:?}");
    out.extend_from_slice(label.as_bytes());
}

/// Appends `v` as serde_json writes an f64: the shortest round-trip digits from
/// `zmij`, and `null` when it is not finite.
pub(crate) fn push_f64(out: &mut Vec<u8>, v: f64) {
    if v.is_finite() {
        out.extend_from_slice(zmij::Buffer::new().format_finite(v).as_bytes());
    } else {
        out.extend_from_slice(b"null");
    }
}

/// Appends an integer in decimal, as serde_json writes it.
pub(crate) fn push_int<I: itoa::Integer>(out: &mut Vec<u8>, v: I) {
    out.extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
}

/// Appends the head every emitter's record starts with, without its closing
/// brace: `{"type":"KIND","emitter":"ID","t_ns":T` (the fix here, the stream's
/// `track` in `publish::dto`).
#[inline]
pub(crate) fn push_record_head(out: &mut Vec<u8>, kind: &'static str, emitter: &str, t_ns: i64) {
    out.extend_from_slice(br#"{"type":""#);
    push_own_label(out, kind);
    out.extend_from_slice(br#"","emitter":""#);
    push_str_contents(out, emitter);
    out.extend_from_slice(br#"","t_ns":"#);
    push_int(out, t_ns);
}

impl FixRecord<'_> {
    /// Appends the record as one JSON line (with its newline): the same bytes as
    /// `serde_json::to_writer` (tested), written field by field because `locate`
    /// writes one per hit and the generic path spends most of its time escaping
    /// the constant field names.
    pub fn write_line(&self, out: &mut Vec<u8>) {
        self.write_fields(out);
        out.extend_from_slice(b"}\n");
    }

    /// Appends the stream's `fix` message (`publish::dto::StreamFixRecord`):
    /// the record with `last_hit_t_ns`, the time of the hit that completed the
    /// window, and no newline. The same bytes as `serde_json` gives (tested).
    pub fn write_stream_message(&self, last_hit_t_ns: i64, out: &mut Vec<u8>) {
        self.write_fields(out);
        out.extend_from_slice(br#","last_hit_t_ns":"#);
        push_int(out, last_hit_t_ns);
        out.push(b'}');
    }

    /// The record's object without its closing brace.
    fn write_fields(&self, out: &mut Vec<u8>) {
        push_record_head(out, self.kind, self.emitter, self.t_ns);
        out.extend_from_slice(br#","lat":"#);
        push_f64(out, self.lat);
        out.extend_from_slice(br#","lon":"#);
        push_f64(out, self.lon);
        out.extend_from_slice(br#","utm_zone":""#);
        push_str_contents(out, self.utm_zone);
        out.extend_from_slice(br#"","easting_m":"#);
        push_f64(out, self.easting_m);
        out.extend_from_slice(br#","northing_m":"#);
        push_f64(out, self.northing_m);
        out.extend_from_slice(br#","drms_m":"#);
        push_f64(out, self.drms_m);
        out.extend_from_slice(br#","ellipse95":{"semi_major_m":"#);
        push_f64(out, self.ellipse95.semi_major_m);
        out.extend_from_slice(br#","semi_minor_m":"#);
        push_f64(out, self.ellipse95.semi_minor_m);
        out.extend_from_slice(br#","orientation_deg":"#);
        push_f64(out, self.ellipse95.orientation_deg);
        out.extend_from_slice(br#"},"sensors":"#);
        self.sensors.write_json(out);
        out.extend_from_slice(br#","method":""#);
        push_own_label(out, self.method);
        out.extend_from_slice(br#"","motion":""#);
        push_own_label(out, self.motion);
        out.push(b'"');
        if let Some(v) = self.sog_mps {
            out.extend_from_slice(br#","sog_mps":"#);
            push_f64(out, v);
        }
        if let Some(v) = self.cog_deg {
            out.extend_from_slice(br#","cog_deg":"#);
            push_f64(out, v);
        }
        if let Some(v) = self.rot_deg_s {
            out.extend_from_slice(br#","rot_deg_s":"#);
            push_f64(out, v);
        }
        out.extend_from_slice(br#","period_s":"#);
        push_f64(out, self.period_s);
        if let Some(v) = self.period_sigma_s {
            out.extend_from_slice(br#","period_sigma_s":"#);
            push_f64(out, v);
        }
        out.extend_from_slice(br#","hdop":"#);
        push_f64(out, self.hdop);
        if let Some(v) = self.chi2 {
            out.extend_from_slice(br#","chi2":"#);
            push_f64(out, v);
        }
        out.extend_from_slice(br#","dof":"#);
        push_int(out, self.dof);
        out.extend_from_slice(br#","hits":"#);
        push_int(out, self.hits);
        if !self.excluded.is_empty() {
            out.extend_from_slice(br#","excluded":["#);
            for (i, x) in self.excluded.iter().enumerate() {
                out.extend_from_slice(if i == 0 {
                    br#"{"sensor":""#
                } else {
                    br#",{"sensor":""#
                });
                push_str_contents(out, x.sensor);
                out.extend_from_slice(br#"","t_ns":"#);
                push_int(out, x.t_ns);
                if let Some(reason) = x.reason {
                    out.extend_from_slice(br#","reason":""#);
                    push_own_label(out, reason);
                    out.push(b'"');
                }
                out.push(b'}');
            }
            out.push(b']');
        }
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
            sensors: SensorIds::new(&fix.sensors, &net.ids, net.ids_json()),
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
    use proptest::prelude::*;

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

    /// A record whose text fields are `text`, whose sensors are `ids` (the last
    /// one also excluded, once with and once without a reason) and whose numbers
    /// are `x`, with every optional number present.
    fn record<'a>(
        ids: &'a [String],
        quoted: &'a JsonIds,
        indices: &'a [SensorIndex],
        text: &'a str,
        x: f64,
    ) -> FixRecord<'a> {
        let last = ids.last().map_or("", String::as_str);
        FixRecord {
            kind: "fix",
            emitter: text,
            t_ns: -1_696_328_102_123_456_789,
            lat: x,
            lon: -x,
            utm_zone: text,
            easting_m: x * 3.0,
            northing_m: x / 7.0,
            drms_m: x,
            ellipse95: EllipseRecord {
                semi_major_m: x,
                semi_minor_m: -x,
                orientation_deg: x * 0.1,
            },
            sensors: SensorIds::new(indices, ids, quoted),
            method: "gauss_newton",
            motion: "constant_velocity",
            sog_mps: Some(x),
            cog_deg: Some(-x),
            rot_deg_s: Some(x / 3.0),
            period_s: x,
            period_sigma_s: Some(x),
            hdop: x,
            chi2: Some(x),
            dof: u32::MAX,
            hits: usize::MAX,
            excluded: vec![
                ExcludedRecord {
                    sensor: last,
                    t_ns: i64::MIN,
                    reason: Some(EXCLUDED_BY_SENSOR_HEALTH),
                },
                ExcludedRecord {
                    sensor: last,
                    t_ns: i64::MAX,
                    reason: None,
                },
            ],
        }
    }

    fn indices(n: usize) -> Vec<SensorIndex> {
        (0..n)
            .map(|i| SensorIndex(u16::try_from(i).expect("few sensors")))
            .collect()
    }

    fn assert_written_as_serde_json_writes_it(rec: &FixRecord<'_>) {
        let mut manual = Vec::new();
        rec.write_line(&mut manual);
        let mut generic = serde_json::to_vec(rec).expect("serialises");
        generic.push(b'\n');
        assert_eq!(
            String::from_utf8_lossy(&manual),
            String::from_utf8_lossy(&generic)
        );
        assert_eq!(manual, generic);
        // The stream's message is the same record with `last_hit_t_ns`.
        for last_hit_t_ns in [i64::MIN, -1, 0, 1_696_328_102_123_456_789, i64::MAX] {
            let mut message = Vec::new();
            rec.write_stream_message(last_hit_t_ns, &mut message);
            let stream = crate::publish::dto::StreamFixRecord {
                fix: rec.clone(),
                last_hit_t_ns: Some(last_hit_t_ns),
            };
            assert_eq!(
                String::from_utf8_lossy(&message),
                serde_json::to_string(&stream).expect("serialises")
            );
        }
    }

    #[test]
    fn ids_with_quotes_backslashes_control_characters_and_unicode_are_escaped_as_serde_json_escapes_them(
    ) {
        let odd = [
            "",
            "\"",
            "\\",
            "R\"1\\",
            "tab\there",
            "new\nline\r",
            "\u{0}\u{1}\u{8}\u{c}\u{1f}",
            "\u{7f}del",
            "é-ß-日本",
            "\u{1d11e}",
            "\u{2028}\u{2029}",
            "/slash</script>",
        ];
        for text in odd {
            let ids: Vec<String> = odd.iter().map(|s| format!("{s}{text}")).collect();
            let idx = indices(ids.len());
            let quoted = JsonIds::of(&ids);
            assert_written_as_serde_json_writes_it(&record(&ids, &quoted, &idx, text, 1.5));
        }
    }

    #[test]
    fn a_byte_needs_escaping_exactly_when_serde_json_escapes_it() {
        for b in 0..=0x7f_u8 {
            let text = format!("a{}a", char::from(b));
            let escaped = serde_json::to_string(&text).expect("a string") != format!("\"{text}\"");
            assert_eq!(needs_escape(text.as_bytes()), escaped, "{b:#x}");
        }
        assert!(!needs_escape(b""));
        assert!(!needs_escape("\u{1d11e}é日本 ~!\u{7f}".as_bytes()));
    }

    #[test]
    fn non_finite_numbers_are_written_as_null_as_serde_json_writes_them() {
        let ids = vec!["R1".to_owned(), "R2".to_owned()];
        let idx = indices(ids.len());
        let quoted = JsonIds::of(&ids);
        for x in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let rec = record(&ids, &quoted, &idx, "E-1", x);
            assert_written_as_serde_json_writes_it(&rec);
            let mut line = Vec::new();
            rec.write_line(&mut line);
            assert!(String::from_utf8_lossy(&line).contains("\"lat\":null"));
        }
    }

    #[test]
    fn extreme_and_awkward_numbers_are_written_as_serde_json_writes_them() {
        let ids = vec!["R1".to_owned()];
        let idx = indices(ids.len());
        let quoted = JsonIds::of(&ids);
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            1e-7,
            1e15,
            1e16,
            1e21,
            1e22,
            123_456_789.123_456_78,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            f64::EPSILON,
            5e-324,
        ] {
            assert_written_as_serde_json_writes_it(&record(&ids, &quoted, &idx, "E-1", x));
        }
    }

    #[test]
    fn absent_optional_fields_no_sensors_and_no_exclusions_are_written_as_serde_json_writes_them() {
        let ids: Vec<String> = Vec::new();
        let idx = indices(0);
        let quoted = JsonIds::of(&ids);
        let mut rec = record(&ids, &quoted, &idx, "E-1", 2.0);
        rec.sog_mps = None;
        rec.cog_deg = None;
        rec.rot_deg_s = None;
        rec.period_sigma_s = None;
        rec.chi2 = None;
        rec.excluded.clear();
        assert_written_as_serde_json_writes_it(&rec);
    }

    #[test]
    fn sensor_ids_are_written_in_the_order_of_their_indices() {
        let ids = vec!["A".to_owned(), "B".to_owned(), "C".to_owned()];
        let idx = vec![SensorIndex(2), SensorIndex(0), SensorIndex(1)];
        let quoted = JsonIds::of(&ids);
        let sensors = SensorIds::new(&idx, &ids, &quoted);
        assert_eq!(sensors.iter().collect::<Vec<_>>(), ["C", "A", "B"]);
        assert_eq!(
            serde_json::to_string(&sensors).expect("serialises"),
            r#"["C","A","B"]"#
        );
        assert_eq!(format!("{sensors:?}"), r#"["C", "A", "B"]"#);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn any_text_and_any_number_are_written_as_serde_json_writes_them(
            text in any::<String>(),
            ids in proptest::collection::vec(any::<String>(), 0..4),
            bits in any::<u64>(),
        ) {
            let idx = indices(ids.len());
            let quoted = JsonIds::of(&ids);
            assert_written_as_serde_json_writes_it(&record(&ids, &quoted, &idx, &text, f64::from_bits(bits)));
        }
    }
}
