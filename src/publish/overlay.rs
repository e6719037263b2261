//! The dashboard's reference overlay: an operator's GeoJSON (coastline, fairway,
//! berths; WGS84 lon/lat as RFC 7946 has it) with every position projected into
//! the network's UTM zone, so the page draws it in the same metres as the traffic
//! and needs no map projection of its own. Pure: text in, JSON out.

use serde_json::{json, Map, Value};

use crate::geo::UtmFrame;

/// Largest overlay file the daemon reads, bytes.
pub const MAX_OVERLAY_BYTES: u64 = 32 << 20;

#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    #[error("cannot read: {0}")]
    Read(#[from] std::io::Error),
    #[error("not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    #[error("not GeoJSON: {0}")]
    NotGeoJson(String),
    #[error("feature {feature}: position {position} is not [lon, lat] in degrees")]
    BadPosition { feature: usize, position: String },
    #[error("feature {feature}: {source}")]
    Projection {
        feature: usize,
        source: crate::geo::GeoError,
    },
    #[error("file is {bytes} bytes, over the limit of {limit} bytes")]
    TooLarge { bytes: u64, limit: u64 },
}

/// The overlay with nothing in it, for a daemon without one configured.
#[must_use]
pub fn empty(utm_zone: &str) -> Value {
    json!({"type": "FeatureCollection", "utm_zone": utm_zone, "features": []})
}

/// Projects a GeoJSON FeatureCollection, Feature or bare geometry: the answer is
/// a FeatureCollection whose coordinates are `[easting_m, northing_m]` in
/// `frame` (named by `utm_zone`), each feature keeping its properties.
pub fn project(text: &str, frame: &UtmFrame, utm_zone: &str) -> Result<Value, OverlayError> {
    let doc: Value = serde_json::from_str(text)?;
    let features: Vec<Value> = match doc.get("type").and_then(Value::as_str) {
        Some("FeatureCollection") => doc
            .get("features")
            .and_then(Value::as_array)
            .cloned()
            .ok_or_else(|| {
                OverlayError::NotGeoJson("a FeatureCollection without features".into())
            })?,
        Some("Feature") => vec![doc],
        Some(_) => vec![json!({"type": "Feature", "geometry": doc, "properties": {}})],
        None => return Err(OverlayError::NotGeoJson("no \"type\" member".into())),
    };
    let mut out = Vec::with_capacity(features.len());
    for (index, feature) in features.iter().enumerate() {
        let Some(geometry) = feature.get("geometry") else {
            return Err(OverlayError::NotGeoJson(format!(
                "feature {index} has no geometry"
            )));
        };
        if geometry.is_null() {
            continue;
        }
        let geometry = project_geometry(geometry, frame, index)?;
        let properties = feature
            .get("properties")
            .cloned()
            .unwrap_or_else(|| Value::Object(Map::new()));
        out.push(json!({"type": "Feature", "geometry": geometry, "properties": properties}));
    }
    Ok(json!({"type": "FeatureCollection", "utm_zone": utm_zone, "features": out}))
}

fn project_geometry(g: &Value, frame: &UtmFrame, feature: usize) -> Result<Value, OverlayError> {
    let kind = g.get("type").and_then(Value::as_str).ok_or_else(|| {
        OverlayError::NotGeoJson(format!("feature {feature}: geometry without type"))
    })?;
    if kind == "GeometryCollection" {
        let parts = g
            .get("geometries")
            .and_then(Value::as_array)
            .ok_or_else(|| OverlayError::NotGeoJson(format!("feature {feature}: no geometries")))?;
        let projected = parts
            .iter()
            .map(|p| project_geometry(p, frame, feature))
            .collect::<Result<Vec<_>, _>>()?;
        return Ok(json!({"type": kind, "geometries": projected}));
    }
    // Nesting depth of positions per geometry type (RFC 7946, 3.1).
    let depth = match kind {
        "Point" => 0,
        "MultiPoint" | "LineString" => 1,
        "MultiLineString" | "Polygon" => 2,
        "MultiPolygon" => 3,
        other => {
            return Err(OverlayError::NotGeoJson(format!(
                "feature {feature}: unknown geometry type {other:?}"
            )))
        }
    };
    let coordinates = g
        .get("coordinates")
        .ok_or_else(|| OverlayError::NotGeoJson(format!("feature {feature}: no coordinates")))?;
    Ok(json!({"type": kind, "coordinates": project_nested(coordinates, depth, frame, feature)?}))
}

fn project_nested(
    v: &Value,
    depth: usize,
    frame: &UtmFrame,
    feature: usize,
) -> Result<Value, OverlayError> {
    if depth == 0 {
        let bad = || OverlayError::BadPosition {
            feature,
            position: v.to_string(),
        };
        let position = v.as_array().ok_or_else(bad)?;
        let (Some(lon), Some(lat)) = (
            position.first().and_then(Value::as_f64),
            position.get(1).and_then(Value::as_f64),
        ) else {
            return Err(bad());
        };
        let (e, n) = frame
            .to_plane(lat, lon)
            .map_err(|source| OverlayError::Projection { feature, source })?;
        // Centimetres are finer than any chart line, and keep the answer small.
        let round = |x: f64| (x * 100.0).round() / 100.0;
        return Ok(json!([round(e), round(n)]));
    }
    let items = v.as_array().ok_or_else(|| {
        OverlayError::NotGeoJson(format!("feature {feature}: coordinates nested too shallow"))
    })?;
    items
        .iter()
        .map(|item| project_nested(item, depth - 1, frame, feature))
        .collect::<Result<Vec<_>, _>>()
        .map(Value::Array)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn frame() -> UtmFrame {
        Config::embedded_default().expect("config").network.frame
    }

    #[test]
    fn a_fairway_line_is_projected_to_the_networks_utm_metres() {
        let frame = frame();
        let text = r#"{"type":"FeatureCollection","features":[
            {"type":"Feature","properties":{"name":"fairway"},
             "geometry":{"type":"LineString","coordinates":[[8.3821,49.2135],[8.3888,49.2262,3.0]]}}]}"#;
        let out = project(text, &frame, "32U").expect("projects");
        assert_eq!(out["utm_zone"], "32U");
        let f = &out["features"][0];
        assert_eq!(f["properties"]["name"], "fairway");
        assert_eq!(f["geometry"]["type"], "LineString");
        let (e, n) = frame.to_plane(49.2135, 8.3821).expect("plane");
        let p = &f["geometry"]["coordinates"][0];
        assert!((p[0].as_f64().expect("e") - e).abs() < 0.01, "{p}");
        assert!((p[1].as_f64().expect("n") - n).abs() < 0.01, "{p}");
        // Roughly 1.4 km north, as the two points lie.
        let q = &f["geometry"]["coordinates"][1];
        let dn = q[1].as_f64().expect("n") - n;
        assert!((1350.0..1500.0).contains(&dn), "{dn}");
    }

    #[test]
    fn polygons_geometry_collections_and_bare_geometries_keep_their_shape() {
        let frame = frame();
        let polygon = r#"{"type":"Polygon","coordinates":[[[8.38,49.21],[8.39,49.21],[8.39,49.22],[8.38,49.21]]]}"#;
        let out = project(polygon, &frame, "32U").expect("projects");
        let ring = &out["features"][0]["geometry"]["coordinates"][0];
        assert_eq!(ring.as_array().map(Vec::len), Some(4));
        let collection = format!(
            r#"{{"type":"Feature","geometry":{{"type":"GeometryCollection","geometries":[{polygon},{{"type":"Point","coordinates":[8.38,49.21]}}]}}}}"#
        );
        let out = project(&collection, &frame, "32U").expect("projects");
        let parts = &out["features"][0]["geometry"]["geometries"];
        assert_eq!(parts[1]["type"], "Point");
        assert!(parts[1]["coordinates"][0].as_f64().is_some());
    }

    #[test]
    fn a_bad_position_names_its_feature_and_nothing_is_served() {
        let frame = frame();
        let text = r#"{"type":"FeatureCollection","features":[
            {"type":"Feature","properties":{},"geometry":{"type":"Point","coordinates":[8.38,49.21]}},
            {"type":"Feature","properties":{},"geometry":{"type":"LineString","coordinates":[[8.38,"north"]]}}]}"#;
        let err = project(text, &frame, "32U").expect_err("bad position");
        assert!(
            matches!(err, OverlayError::BadPosition { feature: 1, .. }),
            "{err}"
        );
        let err = project("[1, 2]", &frame, "32U").expect_err("not GeoJSON");
        assert!(matches!(err, OverlayError::NotGeoJson(_)), "{err}");
        let err = project("{", &frame, "32U").expect_err("not JSON");
        assert!(matches!(err, OverlayError::NotJson(_)), "{err}");
        let far = r#"{"type":"Point","coordinates":[100.0,49.2]}"#;
        let err = project(far, &frame, "32U").expect_err("far outside the zone");
        assert!(
            matches!(err, OverlayError::Projection { feature: 0, .. }),
            "{err}"
        );
    }
}
