//! WGS84 geodetic coordinates <-> UTM plane coordinates for one network's zone.
//!
//! beamfix computes fixes in a flat plane and reports them as latitude and
//! longitude. This module is the only place where the two meet: a
//! [`UtmFrame`] holds one fixed UTM zone for a whole network and converts
//! between the two in both directions.
//!
//! # Units and frames
//!
//! * Geodetic coordinates are latitude and longitude in **decimal degrees**
//!   on the **WGS84** ellipsoid (EPSG:4326), positive north and east.
//!   Latitude is passed first everywhere in this module.
//! * Plane coordinates are `(easting, northing)` in **metres** in the UTM
//!   zone of the frame (EPSG:326zz north, EPSG:327zz south): scale factor
//!   0.9996 on the central meridian, false easting 500 000 m, false northing
//!   0 m in the northern and 10 000 000 m in the southern hemisphere.
//! * No datum shift is ever made: both sides are WGS84.
//! * A frame keeps its zone for every point, even one just across a zone
//!   boundary, so that all the points of a network share one plane. Such a
//!   point simply gets an easting outside the usual 166 km..834 km range.
//!   Only points more than 30 degrees of longitude from the central meridian
//!   (the far side of the globe, for a network) are refused.
//! * The frame is defined for latitudes in [-80, 84] degrees (the UTM
//!   range); outside it, and for non-finite input, every function returns a
//!   [`GeoError`], never NaN and never a panic.
//!
//! # Which crate does the maths, and why
//!
//! The projection is done by [`proj4rs`] 0.3 (a pure-Rust port of PROJ, no
//! C library), whose `+proj=utm` is the "extended"/"exact" transverse
//! Mercator of Poder and Engsager (Krüger series to sixth order in the third
//! flattening, the same algorithm as PROJ's default UTM). The `utm` crate was
//! not used: its lower-order USGS/Snyder series is within 0.3 mm inside a
//! zone but already 0.19 m off 10 degrees from the central meridian, while
//! proj4rs keeps 0.1 mm out to 30 degrees. The tests below check
//! proj4rs to the millimetre against PROJ 9.5.1, GeographicLib 2.1.2 (both
//! its Krüger-series UTM and its exact elliptic-function transverse
//! Mercator, the latter up to 30 degrees off the central meridian) and
//! GeographicLib's published `GeoConvert` example; every point agreed to
//! 0.1 mm. A conversion costs about 0.3 µs in a release build. The zone and
//! band rules (including the Norway and Svalbard exceptions) are written
//! here, because proj4rs only projects for a given zone. A network converts
//! its fixes back to latitude and longitude through an [`InverseLattice`]:
//! proj4rs' inverse at the nodes of a lattice around the sensors, and an
//! interpolation between them within 0.1 µm of it up to 70 degrees of
//! latitude and 1 µm to the edges of the domain.

use std::sync::{Arc, OnceLock};

use proj4rs::proj::Proj;
use proj4rs::transform::transform;

/// Southern limit of UTM, degrees.
const MIN_LAT_DEG: f64 = -80.0;
/// Northern limit of UTM, degrees.
const MAX_LAT_DEG: f64 = 84.0;
/// Distance from the equator to a pole in UTM plane metres: the WGS84
/// quarter meridian (10 001 965.729 m) times the scale factor 0.9996.
const POLE_NORTHING_M: f64 = 10_001_965.729 * 0.9996;
/// Widest longitude offset from the central meridian that a frame accepts,
/// degrees. A network's points are normally within a few degrees; this only
/// keeps out points on the far side of the globe, where the projection is
/// still defined but meaningless for a network (and less accurate).
const MAX_LON_OFFSET_DEG: f64 = 30.0;
/// Latitude band letters from 80 S northwards, 8 degrees each (X is 12).
const BANDS: &[u8; 20] = b"CDEFGHJKLMNPQRSTUVWX";

/// Errors of the coordinate conversions.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum GeoError {
    /// An input coordinate was NaN or infinite.
    #[error("coordinate is not a finite number")]
    NotFinite,
    /// Latitude outside the UTM range [-80, 84] degrees.
    #[error("latitude {lat_deg} deg is outside the UTM range [-80, 84]")]
    LatitudeOutOfRange { lat_deg: f64 },
    /// Longitude outside [-180, 180] degrees.
    #[error("longitude {lon_deg} deg is outside [-180, 180]")]
    LongitudeOutOfRange { lon_deg: f64 },
    /// A zone number outside 1..=60.
    #[error("UTM zone number {number} is outside 1..=60")]
    InvalidZone { number: u8 },
    /// A frame was asked for an empty set of points.
    #[error("no points given to choose a zone from")]
    NoPoints,
    /// A point more than 30 degrees of longitude from the frame's central
    /// meridian.
    #[error("point is {offset_deg} deg of longitude from the central meridian (at most 30)")]
    TooFarFromCentralMeridian { offset_deg: f64 },
    /// The projection library refused the coordinates.
    #[error("projection failed: {0}")]
    Projection(String),
}

/// A UTM zone: number 1..=60 and hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtmZone {
    /// Zone number, 1..=60 (zone 1 is 180 W..174 W).
    pub number: u8,
    /// True for the northern hemisphere (false northing 0 m), false for the
    /// southern one (false northing 10 000 000 m).
    pub north: bool,
}

impl UtmZone {
    /// Standard zone for a longitude/latitude, including the Norway (32V) and Svalbard exceptions.
    ///
    /// Zones are 6 degrees wide, each including its western edge; 180 E
    /// belongs to zone 60. Latitude 0 counts as north.
    pub fn containing(lat_deg: f64, lon_deg: f64) -> Result<UtmZone, GeoError> {
        check_geodetic(lat_deg, lon_deg)?;
        let standard = ((lon_deg + 180.0) / 6.0).floor().clamp(0.0, 59.0) as u8 + 1;
        let number = if (56.0..64.0).contains(&lat_deg) && (3.0..12.0).contains(&lon_deg) {
            // Band V, south-west Norway: zone 32 is widened to 3 E.
            32
        } else if lat_deg >= 72.0 && (0.0..42.0).contains(&lon_deg) {
            // Band X, Svalbard: zones 32, 34 and 36 are not used.
            match lon_deg {
                l if l < 9.0 => 31,
                l if l < 21.0 => 33,
                l if l < 33.0 => 35,
                _ => 37,
            }
        } else {
            standard
        };
        Ok(UtmZone {
            number,
            north: lat_deg >= 0.0,
        })
    }
}

/// Latitude band letter C..X (no I, O) for a latitude in [-80, 84]; None outside.
///
/// Bands are 8 degrees wide from 80 S, each including its southern edge;
/// band X spans 72 N..84 N (both included).
pub fn latitude_band(lat_deg: f64) -> Option<char> {
    if !(MIN_LAT_DEG..=MAX_LAT_DEG).contains(&lat_deg) {
        return None; // also NaN
    }
    let index = (((lat_deg - MIN_LAT_DEG) / 8.0).floor() as usize).min(BANDS.len() - 1);
    BANDS.get(index).map(|&b| char::from(b))
}

/// A network's frame: one fixed zone used for every point of the network
/// (even if a point is just across a zone boundary).
///
/// The projection objects are built once, in [`UtmFrame::new`]; the
/// conversions only evaluate the series.
#[derive(Debug, Clone)]
pub struct UtmFrame {
    zone: UtmZone,
    /// WGS84 longitude/latitude in radians (proj4rs' geographic CRS).
    geographic: Proj,
    /// The zone's projection; `None` if the zone number is not 1..=60.
    plane: Option<Proj>,
}

impl UtmFrame {
    /// Frame for the given zone.
    ///
    /// Never panics: a zone number outside 1..=60 gives a frame whose
    /// conversions all return [`GeoError::InvalidZone`].
    pub fn new(zone: UtmZone) -> UtmFrame {
        let geographic = Proj::from_proj_string("+proj=longlat +datum=WGS84 +no_defs")
            .expect("constant WGS84 geographic definition is valid");
        let south = if zone.north { "" } else { " +south" };
        let definition = format!(
            "+proj=utm +zone={}{south} +datum=WGS84 +units=m +no_defs",
            zone.number
        );
        let plane = (1..=60)
            .contains(&zone.number)
            .then(|| Proj::from_proj_string(&definition).ok())
            .flatten();
        UtmFrame {
            zone,
            geographic,
            plane,
        }
    }

    /// Zone chosen for the centroid of the given points.
    ///
    /// The centroid's latitude is the mean latitude; its longitude is the
    /// circular mean, so a network straddling 180 degrees gets zone 1 or 60,
    /// not a zone on the other side of the Earth. The Norway and Svalbard
    /// exceptions apply to the centroid.
    pub fn for_points(points_lat_lon_deg: &[(f64, f64)]) -> Result<UtmFrame, GeoError> {
        if points_lat_lon_deg.is_empty() {
            return Err(GeoError::NoPoints);
        }
        let (mut sum_lat, mut sum_sin, mut sum_cos) = (0.0, 0.0, 0.0);
        for &(lat, lon) in points_lat_lon_deg {
            check_geodetic(lat, lon)?;
            sum_lat += lat;
            let (s, c) = lon.to_radians().sin_cos();
            sum_sin += s;
            sum_cos += c;
        }
        let count = points_lat_lon_deg.len() as f64;
        let lat = (sum_lat / count).clamp(MIN_LAT_DEG, MAX_LAT_DEG);
        let lon = if sum_sin.hypot(sum_cos) < 1e-9 * count {
            // Longitudes cancel out (e.g. two antipodal points): plain mean.
            points_lat_lon_deg.iter().map(|p| p.1).sum::<f64>() / count
        } else {
            sum_sin.atan2(sum_cos).to_degrees().clamp(-180.0, 180.0)
        };
        UtmZone::containing(lat, lon).map(UtmFrame::new)
    }

    /// The frame's zone.
    pub fn zone(&self) -> UtmZone {
        self.zone
    }

    /// e.g. "32U": zone number plus the latitude band of the given latitude.
    ///
    /// The number alone when the latitude has no band (outside [-80, 84] or
    /// not finite).
    pub fn zone_label(&self, lat_deg: f64) -> String {
        match latitude_band(lat_deg) {
            Some(band) => format!("{}{band}", self.zone.number),
            None => self.zone.number.to_string(),
        }
    }

    /// (easting_m, northing_m); false easting 500 km, false northing 10,000 km in the south.
    ///
    /// Fails for points more than 30 degrees of longitude from the
    /// frame's central meridian.
    pub fn to_plane(&self, lat_deg: f64, lon_deg: f64) -> Result<(f64, f64), GeoError> {
        check_geodetic(lat_deg, lon_deg)?;
        let plane = self.plane()?;
        self.check_lon_offset(lon_deg, 0.0)?;
        let mut point = (lon_deg.to_radians(), lat_deg.to_radians(), 0.0);
        transform(&self.geographic, plane, &mut point).map_err(projection_error)?;
        let (easting, northing) = (point.0, point.1);
        if !(easting.is_finite() && northing.is_finite()) {
            return Err(GeoError::Projection(format!(
                "non-finite result for {lat_deg}, {lon_deg}"
            )));
        }
        Ok((easting, northing))
    }

    /// (lat_deg, lon_deg)
    ///
    /// Fails for plane coordinates beyond a pole, whose latitude is outside
    /// [-80, 84], or that lie more than 30 degrees of longitude from the
    /// central meridian.
    pub fn to_geodetic(&self, easting_m: f64, northing_m: f64) -> Result<(f64, f64), GeoError> {
        if !(easting_m.is_finite() && northing_m.is_finite()) {
            return Err(GeoError::NotFinite);
        }
        let plane = self.plane()?;
        let false_northing = if self.zone.north { 0.0 } else { 10_000_000.0 };
        if (northing_m - false_northing).abs() > POLE_NORTHING_M {
            // The series is periodic in northing: beyond a pole it would
            // silently give a latitude on the far side.
            return Err(GeoError::Projection(format!(
                "northing {northing_m} m is beyond the pole"
            )));
        }
        let mut point = (easting_m, northing_m, 0.0);
        transform(plane, &self.geographic, &mut point).map_err(projection_error)?;
        let (lat, lon) = (point.1.to_degrees(), point.0.to_degrees());
        if !(lat.is_finite() && lon.is_finite()) {
            return Err(GeoError::Projection(format!(
                "non-finite result for {easting_m}, {northing_m}"
            )));
        }
        if !(MIN_LAT_DEG..=MAX_LAT_DEG).contains(&lat) {
            return Err(GeoError::LatitudeOutOfRange { lat_deg: lat });
        }
        // A little slack, so that every point accepted forward comes back.
        self.check_lon_offset(lon, 1e-7)?;
        Ok((lat, lon))
    }

    /// Longitude of the frame's central meridian, degrees.
    fn central_meridian_deg(&self) -> f64 {
        f64::from(self.zone.number) * 6.0 - 183.0
    }

    fn check_lon_offset(&self, lon_deg: f64, slack_deg: f64) -> Result<(), GeoError> {
        let offset_deg = (lon_deg - self.central_meridian_deg() + 540.0).rem_euclid(360.0) - 180.0;
        if offset_deg.abs() > MAX_LON_OFFSET_DEG + slack_deg {
            return Err(GeoError::TooFarFromCentralMeridian { offset_deg });
        }
        Ok(())
    }

    fn plane(&self) -> Result<&Proj, GeoError> {
        self.plane.as_ref().ok_or(GeoError::InvalidZone {
            number: self.zone.number,
        })
    }
}

/// Spacing of an [`InverseLattice`]'s nodes, metres. Interpolating between
/// nodes this far apart is within 0.1 um of the exact inverse up to 70 degrees
/// of latitude (tested: 0.053 um at worst; at 250 m 0.43 um, the error grows
/// as the cube of the spacing) and within 1 um to the domain's edges, where
/// longitude changes fastest (0.67 um at worst, at 84 N; 0.21 um at 80 S).
const LATTICE_SPACING_M: f64 = 125.0;
/// How far an [`InverseLattice`] reaches beyond the points it is built
/// around, metres: past the farthest sensor, beyond a shore radar's range.
const LATTICE_MARGIN_M: f64 = 10_000.0;
/// Most nodes an [`InverseLattice`] may have: a square of 64 km side, 8 MiB
/// (32 bytes a node, allocated when the network is built; 0.9 MiB for the
/// embedded Rhine network), each node converted only once a fix needs it. A
/// network spread wider gets no lattice and is converted exactly.
const LATTICE_MAX_NODES: usize = 1 << 18;

/// An [`InverseLattice`] node: its exact (lat, lon) in degrees once needed,
/// `None` where the exact inverse fails.
type Node = OnceLock<Option<(f64, f64)>>;

/// [`UtmFrame::to_geodetic`] near a network at a fraction of its cost: the
/// exact inverse at the nodes of a square lattice (computed on first use),
/// and between them the biquadratic interpolation of the 3 x 3 nodes around
/// the nearest one, within 0.1 um of the exact inverse up to 70 degrees of
/// latitude and 1 um to the domain's edges (tested).
///
/// The exact inverse (proj4rs' Krüger series, with its sines, hyperbolic
/// functions and arctangents) was 8 % of `locate`'s time, once per fix
/// (docs/performance.md, seventeenth session). Fixes fall within a few
/// kilometres of the sensors, so the lattice covers their bounding box and a
/// margin; beyond it, and wherever a node is outside the frame's domain,
/// [`InverseLattice::to_geodetic`] gives `None` and the caller converts exactly.
#[derive(Clone)]
pub struct InverseLattice {
    frame: UtmFrame,
    /// UTM (easting, northing) of node (0, 0), metres.
    first_m: (f64, f64),
    cols: usize,
    rows: usize,
    /// Node (col, row) at `row * cols + col`, shared by the clones (a node is
    /// the same for all of them).
    nodes: Arc<[Node]>,
}

impl std::fmt::Debug for InverseLattice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InverseLattice")
            .field("zone", &self.frame.zone())
            .field("first_m", &self.first_m)
            .field("cols", &self.cols)
            .field("rows", &self.rows)
            .field("spacing_m", &LATTICE_SPACING_M)
            .finish_non_exhaustive()
    }
}

impl InverseLattice {
    /// A lattice over the bounding box of `points_m` (UTM easting, northing,
    /// metres) and [`LATTICE_MARGIN_M`] around it; `None` for no points, a
    /// non-finite one, or a box that would need more than
    /// [`LATTICE_MAX_NODES`] nodes.
    #[must_use]
    pub fn around(frame: &UtmFrame, points_m: &[(f64, f64)]) -> Option<Self> {
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for &(e, n) in points_m {
            if !(e.is_finite() && n.is_finite()) {
                return None;
            }
            lo = (lo.0.min(e), lo.1.min(n));
            hi = (hi.0.max(e), hi.1.max(n));
        }
        if points_m.is_empty() {
            return None;
        }
        let first_m = (lo.0 - LATTICE_MARGIN_M, lo.1 - LATTICE_MARGIN_M);
        let count = |from: f64, to: f64| ((to - from) / LATTICE_SPACING_M).ceil() as usize + 1;
        let cols = count(first_m.0, hi.0 + LATTICE_MARGIN_M);
        let rows = count(first_m.1, hi.1 + LATTICE_MARGIN_M);
        if cols.checked_mul(rows).is_none_or(|n| n > LATTICE_MAX_NODES) {
            return None;
        }
        Some(Self {
            frame: frame.clone(),
            first_m,
            cols,
            rows,
            nodes: (0..cols * rows).map(|_| OnceLock::new()).collect(),
        })
    }

    /// (lat_deg, lon_deg) of UTM `(easting_m, northing_m)`, or `None` when the
    /// point is not inside the lattice, a node it needs is outside the
    /// frame's domain, or the result is at the domain's edge (where only the
    /// exact inverse can say which side it is on).
    #[must_use]
    pub fn to_geodetic(&self, easting_m: f64, northing_m: f64) -> Option<(f64, f64)> {
        let x = (easting_m - self.first_m.0) / LATTICE_SPACING_M;
        let y = (northing_m - self.first_m.1) / LATTICE_SPACING_M;
        let (cx, cy) = (x.round(), y.round());
        // The nearest node and its eight neighbours must all be nodes (this
        // also turns away NaN).
        let inside = |c: f64, n: usize| c >= 1.0 && c <= n.saturating_sub(2) as f64;
        if !(inside(cx, self.cols) && inside(cy, self.rows)) {
            return None;
        }
        let (col, row) = (cx as usize, cy as usize);
        // Lagrange weights of the nodes at -1, 0 and +1 for an offset in
        // [-1/2, 1/2].
        let weights = |f: f64| [0.5 * f * (f - 1.0), 1.0 - f * f, 0.5 * f * (f + 1.0)];
        let (wx, wy) = (weights(x - cx), weights(y - cy));
        // Summed as offsets from the nearest node, so that the weights' own
        // rounding (their sum is 1 only to rounding) touches only the offsets.
        let (lat0, lon0) = self.node(col, row)?;
        let (mut dlat, mut dlon) = (0.0, 0.0);
        for (j, wy) in wy.iter().enumerate() {
            for (i, wx) in wx.iter().enumerate() {
                let (lat, lon) = self.node(col + i - 1, row + j - 1)?;
                let w = wx * wy;
                dlat += w * (lat - lat0);
                // Across the antimeridian, the neighbour's longitude is 360
                // degrees away from the nearest node's.
                dlon += w * wrap_deg(lon - lon0);
            }
        }
        let (lat, lon) = (lat0 + dlat, wrap_deg(lon0 + dlon));
        let margin_deg = 1e-3;
        let clear_of_edges = (MIN_LAT_DEG + margin_deg..=MAX_LAT_DEG - margin_deg).contains(&lat)
            && wrap_deg(lon - self.frame.central_meridian_deg()).abs()
                <= MAX_LON_OFFSET_DEG - margin_deg;
        clear_of_edges.then_some((lat, lon))
    }

    /// The exact (lat, lon) of node (`col`, `row`), converted on first use.
    fn node(&self, col: usize, row: usize) -> Option<(f64, f64)> {
        *self.nodes[row * self.cols + col].get_or_init(|| {
            let e = self.first_m.0 + col as f64 * LATTICE_SPACING_M;
            let n = self.first_m.1 + row as f64 * LATTICE_SPACING_M;
            self.frame.to_geodetic(e, n).ok()
        })
    }
}

/// `x` (degrees, within 540 of zero) moved by whole turns into [-180, 180]
/// (without `rem_euclid`'s library call, which cost the lattice more than its
/// interpolation).
fn wrap_deg(x: f64) -> f64 {
    if x > 180.0 {
        x - 360.0
    } else if x < -180.0 {
        x + 360.0
    } else {
        x
    }
}

/// Finite, latitude in [-80, 84], longitude in [-180, 180].
fn check_geodetic(lat_deg: f64, lon_deg: f64) -> Result<(), GeoError> {
    if !(lat_deg.is_finite() && lon_deg.is_finite()) {
        return Err(GeoError::NotFinite);
    }
    if !(MIN_LAT_DEG..=MAX_LAT_DEG).contains(&lat_deg) {
        return Err(GeoError::LatitudeOutOfRange { lat_deg });
    }
    if !(-180.0..=180.0).contains(&lon_deg) {
        return Err(GeoError::LongitudeOutOfRange { lon_deg });
    }
    Ok(())
}

fn projection_error(e: proj4rs::errors::Error) -> GeoError {
    GeoError::Projection(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (name, lat_deg, lon_deg, zone, north, easting_m, northing_m).
    ///
    /// Produced with PROJ 9.5.1 through pyproj 3.7.2 (`pip install pyproj`,
    /// PROJ ships in the wheel), WGS84 EPSG:4326 to EPSG:326zz (north) or
    /// EPSG:327zz (south), printed to 0.1 mm:
    ///
    /// ```text
    /// python3 -c "from pyproj import Transformer as T; print('%.4f %.4f' % T.from_crs('EPSG:4326', 'EPSG:32632').transform(49.22, 8.37))"
    /// ```
    ///
    /// (EPSG:4326 takes latitude first.) Each value was also checked to agree
    /// within 1e-9 m with an explicit `+proj=utm +zone=zz [+south]
    /// +ellps=WGS84 +algo=poder_engsager` pipeline, and to the last digit
    /// with GeographicLib 2.1.2 (`echo LAT LON | GeoConvert -u -z 32n -p 4`). The zone is the one the
    /// frame uses, which is deliberately not always the standard zone
    /// (points 3 and more degrees off the central meridian, across a zone
    /// boundary, at a zone edge in both neighbouring zones).
    const PROJ_REFERENCE: &[(&str, f64, f64, u8, bool, f64, f64)] = &[
        (
            "germersheim",
            49.22,
            8.37,
            32,
            true,
            454123.6364,
            5452103.5949,
        ), // EPSG:32632
        ("fuessen", 47.60, 10.70, 32, true, 627787.8432, 5273243.5813), // EPSG:32632
        (
            "three_deg_east_of_cm_9e",
            48.00,
            12.00,
            32,
            true,
            723775.9154,
            5320655.7892,
        ), // EPSG:32632
        (
            "across_boundary_in_32",
            49.00,
            12.50,
            32,
            true,
            755976.7819,
            5433359.8091,
        ), // EPSG:32632
        (
            "zone_edge_6e_in_31",
            50.00,
            6.00,
            31,
            true,
            714984.2367,
            5542944.0186,
        ), // EPSG:32631
        (
            "zone_edge_6e_in_32",
            50.00,
            6.00,
            32,
            true,
            285015.7633,
            5542944.0186,
        ), // EPSG:32632
        (
            "bergen_32v",
            60.39,
            5.32,
            32,
            true,
            297230.2202,
            6700510.1753,
        ), // EPSG:32632
        (
            "cape_town_34s",
            -33.90,
            18.40,
            34,
            false,
            259583.2217,
            6245888.0454,
        ), // EPSG:32734
        (
            "rio_23s",
            -22.90,
            -43.20,
            23,
            false,
            684623.6733,
            7466421.4007,
        ), // EPSG:32723
        (
            "new_york_18n",
            40.7128,
            -74.0060,
            18,
            true,
            583959.3723,
            4507350.9982,
        ), // EPSG:32618
        (
            "high_lat_70n",
            70.00,
            25.00,
            35,
            true,
            423669.3426,
            7767125.1709,
        ), // EPSG:32635
        (
            "longyearbyen_33x",
            78.22,
            15.65,
            33,
            true,
            514813.5273,
            8683004.1533,
        ), // EPSG:32633
        (
            "near_equator_n",
            0.50,
            -78.50,
            17,
            true,
            778265.7783,
            55318.0400,
        ), // EPSG:32617
        (
            "near_equator_s",
            -0.20,
            -78.50,
            17,
            false,
            778274.6307,
            9977872.7878,
        ), // EPSG:32717
        (
            "far_north_84n",
            83.90,
            -30.00,
            27,
            true,
            393654.0336,
            9325252.7598,
        ), // EPSG:32627
        (
            "far_south_80s",
            -79.90,
            166.70,
            58,
            false,
            533277.2417,
            1129089.6126,
        ), // EPSG:32758
    ];

    /// (lat_deg, lon_deg, north, easting_m, northing_m) in zone 31 (central
    /// meridian 3 E), 10, 20 and 30 degrees east of the central meridian.
    ///
    /// Produced with GeographicLib 2.1.2's exact (elliptic-function, Lee)
    /// transverse Mercator, Debian package geographiclib-tools:
    /// `echo LAT LON | TransverseMercatorProj -l 3 -k 0.9996 -p 4`, then
    /// 500 000 m added to x and, for the southern points, 10 000 000 m to y.
    const EXACT_TM_FAR_FROM_CM: &[(f64, f64, bool, f64, f64)] = &[
        (0.0, 13.0, true, 1618481.3242, 0.0000),
        (0.0, 23.0, true, 2772454.3792, 0.0000),
        (0.0, 33.0, true, 4003410.9361, 0.0000),
        (30.0, 13.0, true, 1466939.6922, 3361248.7523),
        (30.0, 23.0, true, 2448540.5983, 3493327.9959),
        (30.0, 33.0, true, 3458646.3296, 3730073.8971),
        (60.0, 13.0, true, 1056351.2596, 6693618.3505),
        (60.0, 23.0, true, 1603890.1050, 6820843.1707),
        (60.0, 33.0, true, 2132525.4644, 7034625.0110),
        (-45.0, 13.0, false, 1288141.0602, 4968166.3777),
        (-45.0, 23.0, false, 2075750.2351, 4818526.8307),
        (-45.0, 33.0, false, 2859847.3600, 4559175.9078),
    ];

    fn frame(number: u8, north: bool) -> UtmFrame {
        UtmFrame::new(UtmZone { number, north })
    }

    /// Metres between two geodetic points a few micrometres apart.
    fn metres_apart((lat_a, lon_a): (f64, f64), (lat_b, lon_b): (f64, f64)) -> f64 {
        let north = (lat_a - lat_b) * 111_132.0;
        let east = (lon_a - lon_b) * 111_320.0 * lat_a.to_radians().cos();
        north.hypot(east)
    }

    #[test]
    fn up_to_70_degrees_of_latitude_the_inverse_lattice_is_within_a_tenth_of_a_micrometre_of_the_exact_inverse(
    ) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let mut worst = 0.0_f64;
        // Networks near the equator, at mid and high latitudes, south, and
        // one kept in a zone whose central meridian (9 E) is 5 degrees away.
        for &(lat, lon, zone) in &[
            (49.22, 8.39, None),
            (47.6, 10.7, None),
            (0.5, 9.0, None),
            (70.0, 25.0, None),
            (-45.0, 170.0, None),
            (60.0, 14.0, None),
            (49.0, 14.0, Some(32)),
        ] {
            let f = zone.map_or_else(
                || UtmFrame::for_points(&[(lat, lon)]).unwrap(),
                |number| frame(number, lat > 0.0),
            );
            let sensor = f.to_plane(lat, lon).unwrap();
            let lattice = InverseLattice::around(&f, &[sensor]).unwrap();
            for _ in 0..20_000 {
                let reach = LATTICE_MARGIN_M - 2.0 * LATTICE_SPACING_M;
                let e = sensor.0 + rng.random_range(-reach..reach);
                let n = sensor.1 + rng.random_range(-reach..reach);
                let got = lattice.to_geodetic(e, n).expect("inside the lattice");
                worst = worst.max(metres_apart(got, f.to_geodetic(e, n).unwrap()));
            }
            // On a node, the exact value itself.
            let node = (
                lattice.first_m.0 + 40.0 * LATTICE_SPACING_M,
                lattice.first_m.1 + 40.0 * LATTICE_SPACING_M,
            );
            assert_eq!(
                lattice.to_geodetic(node.0, node.1),
                f.to_geodetic(node.0, node.1).ok()
            );
        }
        assert!(worst < 1e-7, "worst {worst:e} m");
    }

    #[test]
    fn at_the_domains_edges_the_inverse_lattice_is_within_a_micrometre_and_answers_only_where_the_exact_inverse_does(
    ) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        // Networks 0.05 degree inside 84 N and 80 S: part of each lattice is
        // outside the domain, and the longitudes change fastest with easting.
        for (lat, lon) in [(83.95, 10.0), (-79.95, 10.0)] {
            let f = UtmFrame::for_points(&[(lat, lon)]).unwrap();
            let sensor = f.to_plane(lat, lon).unwrap();
            let lattice = InverseLattice::around(&f, &[sensor]).unwrap();
            let (mut worst, mut interpolated, mut exact_only) = (0.0_f64, 0, 0);
            for _ in 0..20_000 {
                let reach = LATTICE_MARGIN_M - 2.0 * LATTICE_SPACING_M;
                let e = sensor.0 + rng.random_range(-reach..reach);
                let n = sensor.1 + rng.random_range(-reach..reach);
                match (lattice.to_geodetic(e, n), f.to_geodetic(e, n)) {
                    (Some(got), Ok(exact)) => {
                        worst = worst.max(metres_apart(got, exact));
                        interpolated += 1;
                    }
                    (Some(got), Err(err)) => panic!("{e}, {n}: {got:?}, the exact inverse {err}"),
                    (None, _) => exact_only += 1,
                }
            }
            assert!(worst < 1e-6, "{lat}: worst {worst:e} m");
            assert!(
                interpolated > 1_000 && exact_only > 1_000,
                "{lat}: {interpolated} {exact_only}"
            );
        }
    }

    #[test]
    fn beyond_the_inverse_lattice_and_for_bad_input_it_gives_way_to_the_exact_inverse() {
        let f = UtmFrame::for_points(&[(49.22, 8.39)]).unwrap();
        let sensor = f.to_plane(49.22, 8.39).unwrap();
        let lattice = InverseLattice::around(&f, &[sensor]).unwrap();
        let far = LATTICE_MARGIN_M + 2.0 * LATTICE_SPACING_M;
        for (e, n) in [
            (sensor.0 + far, sensor.1),
            (sensor.0 - far, sensor.1),
            (sensor.0, sensor.1 + far),
            (sensor.0, sensor.1 - far),
            (f64::NAN, sensor.1),
            (sensor.0, f64::INFINITY),
        ] {
            assert_eq!(lattice.to_geodetic(e, n), None, "{e}, {n}");
        }
        assert!(InverseLattice::around(&f, &[]).is_none());
        assert!(InverseLattice::around(&f, &[(f64::NAN, 0.0)]).is_none());
        // A spread that would need too many nodes gets no lattice.
        let wide = [
            (sensor.0 - 100_000.0, sensor.1),
            (sensor.0 + 100_000.0, sensor.1 + 200_000.0),
        ];
        assert!(InverseLattice::around(&f, &wide).is_none());
    }

    #[test]
    fn near_the_domains_edge_the_inverse_lattice_leaves_the_answer_to_the_exact_inverse() {
        // A network at 83.99 N: nodes beyond 84 N fail, and points whose
        // neighbourhood holds one, or that are within the edge's margin, are
        // converted exactly (which refuses those past the edge).
        // Scanned northwards 5 m at a time across the edge, on columns 50 m
        // apart (the lattice's rows are not parallels), the band within the
        // margin included, where all the nodes a point needs can still be
        // inside the domain.
        let f = UtmFrame::for_points(&[(83.99, 10.0)]).unwrap();
        let sensor = f.to_plane(83.99, 10.0).unwrap();
        let lattice = InverseLattice::around(&f, &[sensor]).unwrap();
        let (mut interpolated, mut exact_only) = (0, 0);
        for (de, dn) in (-20..=20).flat_map(|de| (0..400).map(move |dn| (de, dn))) {
            let (e, n) = (
                sensor.0 + 50.0 * f64::from(de),
                sensor.1 + 5.0 * f64::from(dn),
            );
            match lattice.to_geodetic(e, n) {
                Some(got) => {
                    assert!(got.0 < MAX_LAT_DEG - 1e-3, "{de} {dn}: {got:?}");
                    let exact = f.to_geodetic(e, n).expect("inside the domain");
                    assert!(metres_apart(got, exact) < 1e-6, "{de} {dn}");
                    interpolated += 1;
                }
                None => exact_only += 1,
            }
        }
        assert!(
            interpolated > 0 && exact_only > 0,
            "{interpolated} {exact_only}"
        );
        assert!(lattice.to_geodetic(sensor.0, sensor.1 + 5_000.0).is_none());
    }

    #[test]
    fn forward_matches_reference_points_to_the_millimetre() {
        let mut worst = 0.0_f64;
        for &(name, lat, lon, zone, north, e_ref, n_ref) in PROJ_REFERENCE {
            let (e, n) = frame(zone, north).to_plane(lat, lon).unwrap();
            let (de, dn) = ((e - e_ref).abs(), (n - n_ref).abs());
            assert!(de < 1e-3 && dn < 1e-3, "{name}: de={de} m dn={dn} m");
            worst = worst.max(de).max(dn);
        }
        println!("max forward deviation from PROJ: {worst:.6} m");
    }

    #[test]
    fn inverse_matches_reference_points_to_1e_8_degrees() {
        let mut worst = 0.0_f64;
        for &(name, lat_ref, lon_ref, zone, north, e, n) in PROJ_REFERENCE {
            let (lat, lon) = frame(zone, north).to_geodetic(e, n).unwrap();
            let (dlat, dlon) = ((lat - lat_ref).abs(), (lon - lon_ref).abs());
            assert!(
                dlat < 1e-8 && dlon < 1e-8,
                "{name}: dlat={dlat} dlon={dlon}"
            );
            worst = worst.max(dlat).max(dlon);
        }
        println!("max inverse deviation from PROJ: {worst:e} deg");
    }

    #[test]
    fn forward_and_inverse_match_exact_transverse_mercator_up_to_30_degrees_off_the_central_meridian(
    ) {
        let mut worst = 0.0_f64;
        for &(lat, lon, north, e_ref, n_ref) in EXACT_TM_FAR_FROM_CM {
            let f = frame(31, north);
            let (e, n) = f.to_plane(lat, lon).unwrap();
            let (de, dn) = ((e - e_ref).abs(), (n - n_ref).abs());
            assert!(de < 1e-3 && dn < 1e-3, "{lat},{lon}: de={de} m dn={dn} m");
            worst = worst.max(de).max(dn);
            let (lat2, lon2) = f.to_geodetic(e_ref, n_ref).unwrap();
            assert!((lat2 - lat).abs() < 1e-8 && (lon2 - lon).abs() < 1e-8);
        }
        println!("max deviation from exact TM: {worst:.6} m");
    }

    /// GeographicLib's documented example: `echo 33.3 44.4 | GeoConvert -u`
    /// prints `38n 444140.54 3684706.36` (centimetres).
    #[test]
    fn forward_matches_geographiclib_geoconvert_published_example() {
        let f = frame(38, true);
        let (e, n) = f.to_plane(33.3, 44.4).unwrap();
        assert!((e - 444140.54).abs() <= 0.005, "e={e}");
        assert!((n - 3684706.36).abs() <= 0.005, "n={n}");
        assert_eq!(
            UtmZone::containing(33.3, 44.4),
            Ok(UtmZone {
                number: 38,
                north: true
            })
        );
        let (lat, lon) = f.to_geodetic(444140.54, 3684706.36).unwrap();
        // 5 mm of rounding is about 5e-8 degrees.
        assert!((lat - 33.3).abs() < 1e-7 && (lon - 44.4).abs() < 1e-7);
    }

    #[test]
    fn round_trip_over_a_zone_is_within_1e_9_degrees() {
        for (f, lat_range) in [
            (frame(32, true), (0.0, 84.0)),
            (frame(34, false), (-80.0, 0.0)),
        ] {
            let cm = f.central_meridian_deg();
            let mut worst = 0.0_f64;
            for i in 0..=80 {
                let lat = lat_range.0 + (lat_range.1 - lat_range.0) * f64::from(i) / 80.0;
                // The zone plus 1.5 degrees beyond each edge.
                for j in 0..=45 {
                    let lon = cm - 4.5 + 9.0 * f64::from(j) / 45.0;
                    let (e, n) = f.to_plane(lat, lon).unwrap();
                    let (lat2, lon2) = f.to_geodetic(e, n).unwrap();
                    worst = worst.max((lat2 - lat).abs()).max((lon2 - lon).abs());
                    assert!(
                        (lat2 - lat).abs() < 1e-9 && (lon2 - lon).abs() < 1e-9,
                        "{lat},{lon} -> {lat2},{lon2}"
                    );
                }
            }
            println!("zone {:?}: worst round trip {worst:e} deg", f.zone());
        }
    }

    #[test]
    fn frame_keeps_its_zone_for_a_point_across_the_boundary() {
        let f = UtmFrame::for_points(&[(49.22, 8.37), (47.6, 10.7), (49.0, 12.5)]).unwrap();
        assert_eq!(f.zone().number, 32);
        // 12.5 E is in zone 33, but the frame stays in 32.
        let (e, n) = f.to_plane(49.0, 12.5).unwrap();
        assert!((e - 755976.7819).abs() < 1e-3 && (n - 5433359.8091).abs() < 1e-3);
    }

    #[test]
    fn southern_frame_uses_a_false_northing_of_10000_km() {
        let (e, n) = frame(34, false).to_plane(0.0, 21.0).unwrap();
        assert!((e - 500_000.0).abs() < 1e-6 && (n - 10_000_000.0).abs() < 1e-6);
        let (e, n) = frame(34, true).to_plane(0.0, 21.0).unwrap();
        assert!((e - 500_000.0).abs() < 1e-6 && n.abs() < 1e-6);
    }

    #[test]
    fn non_finite_input_is_an_error_not_nan() {
        let f = frame(32, true);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(f.to_plane(bad, 8.0), Err(GeoError::NotFinite));
            assert_eq!(f.to_plane(49.0, bad), Err(GeoError::NotFinite));
            assert_eq!(f.to_geodetic(bad, 5e6), Err(GeoError::NotFinite));
            assert_eq!(f.to_geodetic(5e5, bad), Err(GeoError::NotFinite));
            assert_eq!(UtmZone::containing(bad, 8.0), Err(GeoError::NotFinite));
            assert_eq!(UtmZone::containing(49.0, bad), Err(GeoError::NotFinite));
            assert!(UtmFrame::for_points(&[(49.0, 8.0), (bad, 8.0)]).is_err());
        }
    }

    #[test]
    fn latitude_outside_minus_80_to_84_is_an_error() {
        let f = frame(32, true);
        let e = GeoError::LatitudeOutOfRange { lat_deg: 85.0 };
        assert_eq!(f.to_plane(85.0, 9.0), Err(e.clone()));
        assert_eq!(UtmZone::containing(85.0, 9.0), Err(e));
        assert!(matches!(
            f.to_plane(-80.5, 9.0),
            Err(GeoError::LatitudeOutOfRange { .. })
        ));
        assert!(f.to_plane(84.0, 9.0).is_ok());
        assert!(frame(32, false).to_plane(-80.0, 9.0).is_ok());
        // A plane point beyond 84 N is refused on the way back too.
        let (e, n) = f.to_plane(84.0, 9.0).unwrap();
        assert!(matches!(
            f.to_geodetic(e, n + 20_000.0),
            Err(GeoError::LatitudeOutOfRange { .. })
        ));
    }

    #[test]
    fn longitude_outside_minus_180_to_180_is_an_error() {
        let e = GeoError::LongitudeOutOfRange { lon_deg: 181.0 };
        assert_eq!(frame(60, true).to_plane(10.0, 181.0), Err(e.clone()));
        assert_eq!(UtmZone::containing(10.0, 181.0), Err(e));
    }

    #[test]
    fn plane_points_far_outside_the_projection_are_errors_not_panics() {
        let f = frame(32, true);
        for (e, n) in [(1e12, 5e6), (-1e12, 5e6), (5e5, 1e12), (f64::MAX, f64::MAX)] {
            assert!(f.to_geodetic(e, n).is_err(), "{e}, {n}");
        }
        // Far across the globe from the central meridian (9 E), both ways.
        for lon in [-171.0, 40.0, -22.0] {
            assert!(matches!(
                f.to_plane(0.0, lon),
                Err(GeoError::TooFarFromCentralMeridian { .. })
            ));
        }
        let (e, n) = f.to_plane(60.0, 38.9).unwrap();
        assert!((f.to_geodetic(e, n).unwrap().1 - 38.9).abs() < 1e-9);
        // 100 km further east is about 40.7 E, beyond the 30 deg limit.
        assert!(matches!(
            f.to_geodetic(e + 100_000.0, n),
            Err(GeoError::TooFarFromCentralMeridian { .. })
        ));
        // Across the antimeridian the offset wraps: 179 E is 6 deg from 175 W.
        assert!(frame(1, true).to_plane(10.0, 179.0).is_ok());
    }

    #[test]
    fn invalid_zone_number_is_an_error_not_a_panic() {
        for number in [0, 61, 255] {
            let f = frame(number, true);
            assert_eq!(f.to_plane(49.0, 8.0), Err(GeoError::InvalidZone { number }));
            assert_eq!(
                f.to_geodetic(5e5, 5e6),
                Err(GeoError::InvalidZone { number })
            );
        }
    }

    #[test]
    fn standard_zones_follow_six_degree_strips() {
        let zone = |lat, lon| UtmZone::containing(lat, lon).unwrap();
        assert_eq!(
            zone(49.22, 8.37),
            UtmZone {
                number: 32,
                north: true
            }
        );
        assert_eq!(
            zone(-33.9, 18.4),
            UtmZone {
                number: 34,
                north: false
            }
        );
        assert_eq!(zone(40.7, -74.0).number, 18);
        assert_eq!(zone(0.0, 0.0).number, 31);
        assert!(zone(0.0, 0.0).north);
        assert_eq!(zone(10.0, 5.999_999).number, 31);
        assert_eq!(zone(10.0, 6.0).number, 32);
        assert_eq!(zone(10.0, -180.0).number, 1);
        assert_eq!(zone(10.0, 180.0).number, 60);
        assert_eq!(zone(10.0, 179.9).number, 60);
    }

    #[test]
    fn norway_exception_widens_zone_32_in_band_v() {
        let zone = |lat, lon| UtmZone::containing(lat, lon).unwrap().number;
        assert_eq!(zone(60.0, 5.0), 32);
        assert_eq!(zone(60.39, 5.32), 32); // Bergen
        assert_eq!(zone(56.0, 3.0), 32);
        assert_eq!(zone(63.99, 3.0), 32);
        assert_eq!(zone(60.0, 2.99), 31);
        assert_eq!(zone(55.99, 5.0), 31); // band U: no exception
        assert_eq!(zone(64.0, 5.0), 31); // band W: no exception
        assert_eq!(zone(60.0, 12.0), 33);
    }

    #[test]
    fn svalbard_exception_uses_zones_31_33_35_37_in_band_x() {
        let zone = |lat, lon| UtmZone::containing(lat, lon).unwrap().number;
        assert_eq!(zone(78.22, 15.65), 33); // Longyearbyen
        assert_eq!(zone(78.0, 0.0), 31);
        assert_eq!(zone(78.0, 8.99), 31);
        assert_eq!(zone(78.0, 9.0), 33);
        assert_eq!(zone(78.0, 20.99), 33);
        assert_eq!(zone(78.0, 21.0), 35);
        assert_eq!(zone(80.0, 32.99), 35);
        assert_eq!(zone(80.0, 33.0), 37);
        assert_eq!(zone(84.0, 41.99), 37);
        assert_eq!(zone(78.0, 42.0), 38); // east of the exception
        assert_eq!(zone(78.0, -0.01), 30); // west of the exception
        assert_eq!(zone(71.99, 10.0), 32); // band W: no exception
    }

    #[test]
    fn latitude_bands_run_from_c_to_x_without_i_and_o() {
        assert_eq!(latitude_band(-80.0), Some('C'));
        assert_eq!(latitude_band(-72.01), Some('C'));
        assert_eq!(latitude_band(-72.0), Some('D'));
        assert_eq!(latitude_band(-0.01), Some('M'));
        assert_eq!(latitude_band(0.0), Some('N'));
        assert_eq!(latitude_band(49.22), Some('U'));
        assert_eq!(latitude_band(60.0), Some('V'));
        assert_eq!(latitude_band(71.99), Some('W'));
        assert_eq!(latitude_band(72.0), Some('X'));
        assert_eq!(latitude_band(84.0), Some('X'));
        assert_eq!(latitude_band(84.01), None);
        assert_eq!(latitude_band(-80.01), None);
        assert_eq!(latitude_band(f64::NAN), None);
        assert_eq!(latitude_band(f64::INFINITY), None);
        let all: String = (0..20)
            .filter_map(|i| latitude_band(-80.0 + 8.0 * f64::from(i) + 4.0))
            .collect();
        assert_eq!(all, "CDEFGHJKLMNPQRSTUVWX");
    }

    #[test]
    fn zone_label_is_zone_number_and_band() {
        let f = frame(32, true);
        assert_eq!(f.zone_label(49.22), "32U");
        assert_eq!(f.zone_label(60.39), "32V");
        assert_eq!(frame(34, false).zone_label(-33.9), "34H");
        assert_eq!(frame(7, true).zone_label(10.0), "7P");
        assert_eq!(f.zone_label(f64::NAN), "32");
    }

    #[test]
    fn for_points_picks_the_zone_of_the_centroid() {
        let f = UtmFrame::for_points(&[(49.22, 8.37), (47.6, 10.7)]).unwrap();
        assert_eq!(
            f.zone(),
            UtmZone {
                number: 32,
                north: true
            }
        );
        let f = UtmFrame::for_points(&[(-33.9, 18.4), (-34.1, 18.9)]).unwrap();
        assert_eq!(
            f.zone(),
            UtmZone {
                number: 34,
                north: false
            }
        );
        // Straddling the antimeridian: zone 60 or 1, not zone 30/31.
        let f = UtmFrame::for_points(&[(-17.0, 179.5), (-17.0, -179.9)]).unwrap();
        assert_eq!(f.zone().number, 60);
        let f = UtmFrame::for_points(&[(-17.0, 179.9), (-17.0, -179.5)]).unwrap();
        assert_eq!(f.zone().number, 1);
        // Norway exception applies to the centroid.
        let f = UtmFrame::for_points(&[(60.3, 5.2), (60.5, 5.4)]).unwrap();
        assert_eq!(f.zone().number, 32);
        assert_eq!(UtmFrame::for_points(&[]).err(), Some(GeoError::NoPoints));
        assert!(matches!(
            UtmFrame::for_points(&[(49.0, 8.0), (85.0, 8.0)]),
            Err(GeoError::LatitudeOutOfRange { .. })
        ));
    }

    /// Timing: `cargo test --release -- --ignored --nocapture conversion_speed`.
    #[test]
    #[ignore]
    fn conversion_speed_is_well_under_a_microsecond() {
        use std::hint::black_box;
        use std::time::Instant;
        let f = frame(32, true);
        const N: u32 = 2_000_000;
        let t = Instant::now();
        let mut acc = 0.0;
        for i in 0..N {
            let k = f64::from(i % 1000) * 1e-3;
            let (e, n) = f
                .to_plane(black_box(47.0 + k), black_box(7.0 + 3.0 * k))
                .unwrap();
            acc += e + n;
        }
        let fwd = t.elapsed().as_nanos() as f64 / f64::from(N);
        let t = Instant::now();
        for i in 0..N {
            let k = f64::from(i % 1000);
            let (lat, lon) = f
                .to_geodetic(
                    black_box(400_000.0 + 200.0 * k),
                    black_box(5_200_000.0 + 300.0 * k),
                )
                .unwrap();
            acc += lat + lon;
        }
        let inv = t.elapsed().as_nanos() as f64 / f64::from(N);
        black_box(acc);
        println!("to_plane: {fwd:.0} ns/call, to_geodetic: {inv:.0} ns/call");
        if !cfg!(debug_assertions) {
            assert!(fwd < 1000.0 && inv < 1000.0);
        }
    }
}
