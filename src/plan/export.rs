//! The coverage map as CSV (one row per cell) and as GeoJSON (one feature per
//! error class: the class's cells merged into row runs, WGS84 rectangles), for
//! GIS tools and web maps.

use std::fmt::Write as _;

use nalgebra::Vector2;
use serde_json::{json, Value};

use super::grid::CoverageMap;
use crate::config::Network;

/// CSV: `easting_m,northing_m,lat,lon,crlb_drms_m,r95_m,hdop,near_singular`
/// (and `paper_drms_m` when computed); empty fields where the bound does not
/// exist. Coordinates are the cell centres, UTM of the network's zone.
#[must_use]
pub fn csv(map: &CoverageMap, net: &Network) -> String {
    let g = &map.grid;
    let mut s = String::with_capacity(g.len() * 80);
    s.push_str("easting_m,northing_m,lat,lon,crlb_drms_m,r95_m,hdop,near_singular");
    if map.has_paper() {
        s.push_str(",paper_drms_m");
    }
    s.push('\n');
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.6}"));
    for iy in 0..g.ny {
        for ix in 0..g.nx {
            let i = g.index(ix, iy);
            let c = g.centre(ix, iy);
            let utm = net.to_utm(c);
            let (lat, lon) = net.to_geodetic(c).unwrap_or((f64::NAN, f64::NAN));
            let _ = write!(
                s,
                "{:.2},{:.2},{lat:.7},{lon:.7},{},{},{},{}",
                utm.x,
                utm.y,
                opt(map.drms_m(i)),
                opt(map.r95_m(i)),
                opt(map.hdop(i)),
                map.near_singular(i)
            );
            if map.has_paper() {
                let _ = write!(s, ",{}", opt(map.paper_drms_m(i)));
            }
            s.push('\n');
        }
    }
    s
}

/// The class of a DRMS among ascending thresholds: `k` for values at most
/// `thresholds[k]`, `thresholds.len()` above the last, `None` near-singular.
#[must_use]
pub fn class_of(map: &CoverageMap, i: usize, thresholds_m: &[f64]) -> Option<usize> {
    if map.near_singular(i) {
        return None;
    }
    let d = map.drms_m(i)?;
    Some(
        thresholds_m
            .iter()
            .position(|t| d <= *t)
            .unwrap_or(thresholds_m.len()),
    )
}

fn class_label(k: Option<usize>, thresholds_m: &[f64]) -> String {
    match k {
        None => "near-singular".into(),
        Some(0) => format!("<= {} m", thresholds_m[0]),
        Some(k) if k == thresholds_m.len() => format!("> {} m", thresholds_m[k - 1]),
        Some(k) => format!("{} to {} m", thresholds_m[k - 1], thresholds_m[k]),
    }
}

/// GeoJSON FeatureCollection: one MultiPolygon per class (property `class`,
/// `max_drms_m` the class's upper limit or null), plus the active sensors as
/// points. Rings are WGS84 (lon, lat).
#[must_use]
pub fn geojson(map: &CoverageMap, net: &Network, thresholds_m: &[f64], active: &[usize]) -> Value {
    let g = &map.grid;
    let classes = thresholds_m.len() + 2; // classes 0..=len, plus near-singular
    let mut polys: Vec<Vec<Value>> = vec![Vec::new(); classes];
    let slot = |k: Option<usize>| k.unwrap_or(thresholds_m.len() + 1);
    let corner = |p: Vector2<f64>| -> Value {
        let (lat, lon) = net.to_geodetic(p).unwrap_or((f64::NAN, f64::NAN));
        json!([round7(lon), round7(lat)])
    };
    for iy in 0..g.ny {
        let mut ix = 0;
        while ix < g.nx {
            let k = class_of(map, g.index(ix, iy), thresholds_m);
            let start = ix;
            while ix < g.nx && class_of(map, g.index(ix, iy), thresholds_m) == k {
                ix += 1;
            }
            let lo = g.min_m + Vector2::new(start as f64, iy as f64) * g.cell_m;
            let hi = g.min_m + Vector2::new(ix as f64, iy as f64 + 1.0) * g.cell_m;
            let ring = vec![
                corner(lo),
                corner(Vector2::new(hi.x, lo.y)),
                corner(hi),
                corner(Vector2::new(lo.x, hi.y)),
                corner(lo),
            ];
            polys[slot(k)].push(json!([ring]));
        }
    }
    let mut features = Vec::new();
    for (s, p) in polys.into_iter().enumerate() {
        if p.is_empty() {
            continue;
        }
        let k = (s <= thresholds_m.len()).then_some(s);
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "MultiPolygon", "coordinates": p},
            "properties": {
                "kind": "coverage_class",
                "class": class_label(k, thresholds_m),
                "max_drms_m": k.and_then(|k| thresholds_m.get(k)),
            }
        }));
    }
    for &i in active {
        let (lat, lon) = net.lat_lon_deg[i];
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": {"kind": "sensor", "id": net.ids[i]}
        }));
    }
    let (lo, hi) = (net.to_utm(g.min_m), net.to_utm(g.max_m()));
    json!({
        "type": "FeatureCollection",
        "features": features,
        "properties": {
            "metric": "crlb_drms_m",
            "cell_m": g.cell_m,
            "extent_utm_m": [lo.x, lo.y, hi.x, hi.y],
            "share_within_m": thresholds_m
                .iter()
                .map(|t| json!({"threshold_m": t, "share": map.share_within(*t)}))
                .collect::<Vec<_>>(),
        }
    })
}

fn round7(x: f64) -> f64 {
    (x * 1e7).round() / 1e7
}
