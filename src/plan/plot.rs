//! The pictures, as PNG bytes: the annotated coverage map (log colour scale,
//! class boundaries, sensors, topology marks, legend, scale bar, UTM axes), the
//! bare raster of the map (one pixel per cell, for overlays), and per-vessel
//! error line graphs like the paper's.
//!
//! Drawn with `plotters` into an RGB buffer with its pure-Rust text renderer and
//! an embedded DejaVu Sans, so no system font or font library is needed; encoded
//! with `png`.

use std::sync::OnceLock;

use nalgebra::Vector2;
use plotters::coord::ReverseCoordTranslate;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::export::class_of;
use super::grid::CoverageMap;
use super::topology::Topology;
use super::PlanError;
use crate::config::Network;

static FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

fn ensure_font() -> Result<(), PlanError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok());
    ok.then_some(())
        .ok_or_else(|| PlanError::Picture("the embedded font did not load".into()))
}

fn picture_error(e: impl std::fmt::Display) -> PlanError {
    PlanError::Picture(e.to_string())
}

/// Encodes an RGB8 buffer as PNG.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, PlanError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(picture_error)?;
        w.write_image_data(rgb).map_err(picture_error)?;
    }
    Ok(out)
}

/// The colour of near-singular cells.
pub const SINGULAR_RGB: [u8; 3] = [150, 150, 150];

/// A logarithmic colour scale from `lo_m` (dark blue) to `hi_m` (yellow),
/// viridis-like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogScale {
    pub lo_m: f64,
    pub hi_m: f64,
}

const ANCHORS: [[f64; 3]; 6] = [
    [68.0, 1.0, 84.0],
    [65.0, 68.0, 135.0],
    [42.0, 120.0, 142.0],
    [34.0, 168.0, 132.0],
    [122.0, 209.0, 81.0],
    [253.0, 231.0, 37.0],
];

impl LogScale {
    /// Whole decades around the map's finite values (at most six decades, from
    /// its smallest value up).
    #[must_use]
    pub fn for_map(map: &CoverageMap) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
        for i in 0..map.grid.len() {
            if let Some(d) = map.drms_m(i).filter(|_| !map.near_singular(i)) {
                lo = lo.min(d);
                hi = hi.max(d);
            }
        }
        if !lo.is_finite() || !(hi > 0.0) {
            return Self {
                lo_m: 0.1,
                hi_m: 1000.0,
            };
        }
        let lo_m = 10f64.powf(lo.max(1e-4).log10().floor());
        let hi_m = 10f64.powf(hi.log10().ceil()).clamp(lo_m * 10.0, lo_m * 1e6);
        Self { lo_m, hi_m }
    }

    /// Position of a value on the scale, 0 to 1.
    #[must_use]
    pub fn fraction(&self, v: f64) -> f64 {
        ((v.log10() - self.lo_m.log10()) / (self.hi_m.log10() - self.lo_m.log10())).clamp(0.0, 1.0)
    }

    #[must_use]
    pub fn rgb(&self, v: Option<f64>) -> [u8; 3] {
        let Some(v) = v else { return SINGULAR_RGB };
        let f = self.fraction(v) * (ANCHORS.len() - 1) as f64;
        let k = (f as usize).min(ANCHORS.len() - 2);
        let t = f - k as f64;
        std::array::from_fn(|c| (ANCHORS[k][c] * (1.0 - t) + ANCHORS[k + 1][c] * t).round() as u8)
    }
}

fn cell_rgb(map: &CoverageMap, scale: &LogScale, i: usize) -> [u8; 3] {
    if map.near_singular(i) {
        SINGULAR_RGB
    } else {
        scale.rgb(map.drms_m(i))
    }
}

/// The bare raster: one pixel per cell, north up, no axes, legend or margin, so
/// that its pixels cover exactly the grid's extent.
pub fn plain_raster(map: &CoverageMap, scale: &LogScale) -> Result<Vec<u8>, PlanError> {
    let g = &map.grid;
    let mut rgb = Vec::with_capacity(g.len() * 3);
    for row in 0..g.ny {
        let iy = g.ny - 1 - row;
        for ix in 0..g.nx {
            rgb.extend_from_slice(&cell_rgb(map, scale, g.index(ix, iy)));
        }
    }
    encode_png(&rgb, g.nx as u32, g.ny as u32)
}

/// What the annotated map shows.
#[derive(Debug, Clone)]
pub struct MapPicture<'a> {
    pub map: &'a CoverageMap,
    pub net: &'a Network,
    /// Indices (in `net`) of the sensors on; the others are drawn hollow.
    pub active: &'a [usize],
    pub title: String,
    pub thresholds_m: &'a [f64],
    pub topology: &'a Topology,
}

const LEGEND_W: u32 = 250;

/// A scale-bar length (m): a round number near a fifth of `width_m`.
fn scale_bar_m(width_m: f64) -> f64 {
    let target = width_m / 5.0;
    let decade = 10f64.powf(target.log10().floor());
    [1.0, 2.0, 5.0]
        .iter()
        .map(|k| k * decade)
        .rfind(|l| *l <= target)
        .unwrap_or(decade)
}

/// The annotated coverage map.
pub fn coverage_png(p: &MapPicture<'_>) -> Result<Vec<u8>, PlanError> {
    ensure_font()?;
    let map = p.map;
    let g = &map.grid;
    let scale = LogScale::for_map(map);
    // Plot area with square metres, 700 px on its longer side.
    let aspect = g.ny as f64 / g.nx as f64;
    let (plot_w, plot_h) = if aspect <= 1.0 {
        (760.0, (760.0 * aspect).max(200.0))
    } else {
        ((760.0 / aspect).max(200.0), 760.0)
    };
    let (left_label, bottom_label, top, margin) = (95u32, 55u32, 40u32, 15u32);
    let left_w = plot_w as u32 + left_label + 2 * margin;
    let width = left_w + LEGEND_W;
    let height = (plot_h as u32 + bottom_label + top + 2 * margin).max(560);
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(picture_error)?;
        let (left, right) = root.split_horizontally(left_w);
        let lo = p.net.to_utm(g.min_m);
        let hi = p.net.to_utm(g.max_m());
        let zone = p.net.frame.zone().number;
        let mut chart = ChartBuilder::on(&left)
            .margin(margin)
            .caption(&p.title, (FONT, 18))
            .x_label_area_size(bottom_label)
            .y_label_area_size(left_label)
            .build_cartesian_2d(lo.x..hi.x, lo.y..hi.y)
            .map_err(picture_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(6)
            .y_labels(8)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc(format!("UTM zone {zone} easting, m"))
            .y_desc("UTM northing, m")
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 14))
            .draw()
            .map_err(picture_error)?;
        // The heatmap, pixel by pixel, with the class boundaries in black.
        let area = chart.plotting_area();
        let (xr, yr) = area.get_pixel_range();
        let (pw, ph) = ((xr.end - xr.start) as usize, (yr.end - yr.start) as usize);
        let origin = p.net.origin_m;
        let mut cls: Vec<Option<Option<usize>>> = Vec::with_capacity(pw * ph);
        let mut cell: Vec<Option<usize>> = Vec::with_capacity(pw * ph);
        for py in yr.clone() {
            for px in xr.clone() {
                let c = area
                    .as_coord_spec()
                    .reverse_translate((px, py))
                    .and_then(|(e, n)| g.cell_of(Vector2::new(e, n) - origin))
                    .map(|(ix, iy)| g.index(ix, iy));
                cell.push(c);
                cls.push(c.map(|i| class_of(map, i, p.thresholds_m)));
            }
        }
        for y in 0..ph {
            for x in 0..pw {
                let k = y * pw + x;
                let Some(i) = cell[k] else { continue };
                let edge =
                    (x + 1 < pw && cls[k + 1] != cls[k]) || (y + 1 < ph && cls[k + pw] != cls[k]);
                let rgb = if edge {
                    [0, 0, 0]
                } else {
                    cell_rgb(map, &scale, i)
                };
                root.draw_pixel(
                    (xr.start + x as i32, yr.start + y as i32),
                    &RGBColor(rgb[0], rgb[1], rgb[2]),
                )
                .map_err(picture_error)?;
            }
        }
        let to_utm = |v: Vector2<f64>| {
            let u = v + origin;
            (u.x, u.y)
        };
        // Topology: danger circles and the lines through a trio's pairs.
        let inside = |(e, n): (f64, f64)| e >= lo.x && e <= hi.x && n >= lo.y && n <= hi.y;
        for c in &p.topology.danger_circles {
            let pts: Vec<(f64, f64)> = (0..=360)
                .map(|k| {
                    let a = f64::from(k).to_radians();
                    to_utm(c.centre_m + c.radius_m * Vector2::new(a.cos(), a.sin()))
                })
                .collect();
            for seg in pts.windows(2).step_by(2) {
                if inside(seg[0]) && inside(seg[1]) {
                    chart
                        .draw_series(LineSeries::new(seg.to_vec(), RED.stroke_width(2)))
                        .map_err(picture_error)?;
                }
            }
        }
        let span = (g.max_m() - g.min_m).norm();
        for (q, d) in &p.topology.lines {
            let pts: Vec<(f64, f64)> = (-100..=100)
                .map(|k| to_utm(q + d * span * f64::from(k) / 50.0))
                .filter(|x| inside(*x))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, MAGENTA.stroke_width(1)))
                .map_err(picture_error)?;
        }
        // Sensors.
        for (i, pos) in p.net.positions_m.iter().enumerate() {
            let at = to_utm(*pos);
            let on = p.active.contains(&i);
            let style = if on {
                RED.filled()
            } else {
                BLACK.stroke_width(2)
            };
            chart
                .draw_series(std::iter::once(Circle::new(at, 6, style)))
                .map_err(picture_error)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!(" {}", p.net.ids[i]),
                    at,
                    (FONT, 14).into_font().color(&BLACK),
                )))
                .map_err(picture_error)?;
        }
        // Scale bar, bottom left.
        let w = hi.x - lo.x;
        let l = scale_bar_m(w);
        let (x0, y0) = (lo.x + 0.05 * w, lo.y + 0.04 * (hi.y - lo.y));
        chart
            .draw_series(LineSeries::new(
                vec![(x0, y0), (x0 + l, y0)],
                BLACK.stroke_width(4),
            ))
            .map_err(picture_error)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{l:.0} m"),
                (x0, y0 + 0.025 * (hi.y - lo.y)),
                (FONT, 14).into_font().color(&BLACK),
            )))
            .map_err(picture_error)?;
        draw_legend(&right, &scale, p, map)?;
        root.present().map_err(picture_error)?;
    }
    encode_png(&buf, width, height)
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    scale: &LogScale,
    p: &MapPicture<'_>,
    map: &CoverageMap,
) -> Result<(), PlanError> {
    let font = (FONT, 13).into_font().color(&BLACK);
    let (bx, by, bw, bh) = (20i32, 60i32, 28i32, 300i32);
    area.draw(&Text::new("CRLB DRMS, m (log)", (10, 35), font.clone()))
        .map_err(picture_error)?;
    for y in 0..bh {
        let v = scale.lo_m * (scale.hi_m / scale.lo_m).powf(1.0 - f64::from(y) / f64::from(bh));
        let c = scale.rgb(Some(v));
        area.draw(&Rectangle::new(
            [(bx, by + y), (bx + bw, by + y + 1)],
            RGBColor(c[0], c[1], c[2]).filled(),
        ))
        .map_err(picture_error)?;
    }
    let y_of = |v: f64| by + ((1.0 - scale.fraction(v)) * f64::from(bh)) as i32;
    let mut v = scale.lo_m;
    while v <= scale.hi_m * 1.0001 {
        let y = y_of(v);
        area.draw(&PathElement::new(
            vec![(bx + bw, y), (bx + bw + 5, y)],
            BLACK,
        ))
        .map_err(picture_error)?;
        area.draw(&Text::new(format_m(v), (bx + bw + 8, y - 7), font.clone()))
            .map_err(picture_error)?;
        v *= 10.0;
    }
    for t in p.thresholds_m {
        if *t >= scale.lo_m && *t <= scale.hi_m {
            let y = y_of(*t);
            area.draw(&PathElement::new(
                vec![(bx - 6, y), (bx + bw, y)],
                BLACK.stroke_width(2),
            ))
            .map_err(picture_error)?;
        }
    }
    let mut y = by + bh + 30;
    let mut item = |label: String, draw: &dyn Fn(i32) -> Result<(), PlanError>| {
        draw(y)?;
        area.draw(&Text::new(label, (45, y - 7), font.clone()))
            .map_err(picture_error)?;
        y += 24;
        Ok::<(), PlanError>(())
    };
    item("sensor on".into(), &|y| {
        area.draw(&Circle::new((25, y), 6, RED.filled()))
            .map_err(picture_error)
    })?;
    item("sensor off".into(), &|y| {
        area.draw(&Circle::new((25, y), 6, BLACK.stroke_width(2)))
            .map_err(picture_error)
    })?;
    item(
        format!("near-singular (HDOP > {})", map.assumptions.singular_hdop),
        &|y| {
            area.draw(&Rectangle::new(
                [(18, y - 6), (32, y + 6)],
                RGBColor(SINGULAR_RGB[0], SINGULAR_RGB[1], SINGULAR_RGB[2]).filled(),
            ))
            .map_err(picture_error)
        },
    )?;
    let classes: Vec<String> = p.thresholds_m.iter().map(|t| format_m(*t)).collect();
    item(format!("class edges: {} m", classes.join(", ")), &|y| {
        area.draw(&PathElement::new(
            vec![(15, y), (35, y)],
            BLACK.stroke_width(2),
        ))
        .map_err(picture_error)
    })?;
    if !p.topology.danger_circles.is_empty() {
        item("danger circle".into(), &|y| {
            area.draw(&PathElement::new(
                vec![(15, y), (35, y)],
                RED.stroke_width(2),
            ))
            .map_err(picture_error)
        })?;
        item("baseline (paper: no circle)".into(), &|y| {
            area.draw(&PathElement::new(
                vec![(15, y), (35, y)],
                MAGENTA.stroke_width(1),
            ))
            .map_err(picture_error)
        })?;
    }
    let a = &map.assumptions;
    for line in [
        format!("period {} s, {} rotation(s)", a.period_s, a.rotations),
        if a.period_known {
            "period known".to_string()
        } else {
            "period estimated".to_string()
        },
        format!(
            "cell {:.1} m, {} x {}",
            map.grid.cell_m, map.grid.nx, map.grid.ny
        ),
    ] {
        item(line, &|_| Ok(()))?;
    }
    Ok(())
}

fn format_m(v: f64) -> String {
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').to_string()
    }
}

/// One line of a line graph: a label, values per position (`None` where there
/// is no fix), and a colour.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub values_m: Vec<Option<f64>>,
    pub rgb: [u8; 3],
}

/// Error per position (P1, P2, ...) for several sensor sets, log scale, with the
/// threshold as a dashed line, like the paper's line graphs.
pub fn error_graph_png(
    title: &str,
    series: &[Series],
    threshold_m: Option<f64>,
) -> Result<Vec<u8>, PlanError> {
    ensure_font()?;
    let n = series.iter().map(|s| s.values_m.len()).max().unwrap_or(0);
    if n == 0 {
        return Err(PlanError::NoDemand);
    }
    let vals = series
        .iter()
        .flat_map(|s| s.values_m.iter().flatten().copied())
        .chain(threshold_m);
    let (lo, hi) = vals.fold((f64::INFINITY, 0.0_f64), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() {
        return Err(PlanError::NoDemand);
    }
    let lo = 10f64.powf(lo.max(1e-4).log10().floor());
    let hi = 10f64.powf(hi.log10().ceil()).max(lo * 10.0);
    let (width, height) = (1000u32, 480u32);
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(picture_error)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(15)
            .caption(title, (FONT, 18))
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.5..(n as f64 + 0.5), (lo..hi).log_scale())
            .map_err(picture_error)?;
        chart
            .configure_mesh()
            .x_labels(n.min(30))
            .x_label_formatter(&|v| format!("P{}", v.round() as i64))
            .y_label_formatter(&|v| format_m(*v))
            .x_desc("position")
            .y_desc("predicted error (DRMS), m")
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 14))
            .draw()
            .map_err(picture_error)?;
        for s in series {
            let colour = RGBColor(s.rgb[0], s.rgb[1], s.rgb[2]);
            let pts: Vec<(f64, f64)> = s
                .values_m
                .iter()
                .enumerate()
                .filter_map(|(k, v)| v.map(|v| (k as f64 + 1.0, v.max(lo))))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(picture_error)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.filled())))
                .map_err(picture_error)?;
        }
        if let Some(t) = threshold_m {
            let dashes: Vec<(f64, f64)> = (0..=4 * n).map(|k| (0.5 + k as f64 / 4.0, t)).collect();
            for seg in dashes.windows(2).step_by(2) {
                chart
                    .draw_series(LineSeries::new(seg.to_vec(), RED.stroke_width(1)))
                    .map_err(picture_error)?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(picture_error)?;
        root.present().map_err(picture_error)?;
    }
    encode_png(&buf, width, height)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::plan::grid::{coverage_map, ActiveSet, Assumptions, Grid};

    fn decode(png_bytes: &[u8]) -> (u32, u32) {
        let d = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let r = d.read_info().expect("png");
        (r.info().width, r.info().height)
    }

    #[test]
    fn the_plain_raster_has_one_pixel_per_cell_and_the_map_draws() {
        let cfg = Config::embedded_default().expect("config");
        let set = ActiveSet::from_config(&cfg, None);
        let a = Assumptions::from_config(&cfg);
        let grid = Grid::around(&set.positions_m, 200.0, 50).expect("grid");
        let map = coverage_map(grid, &set, &a, None, 1).expect("map");
        let raw = plain_raster(&map, &LogScale::for_map(&map)).expect("png");
        assert_eq!(decode(&raw), (grid.nx as u32, grid.ny as u32));
        let all: Vec<usize> = (0..cfg.network.len()).collect();
        let pic = coverage_png(&MapPicture {
            map: &map,
            net: &cfg.network,
            active: &all,
            title: "test".into(),
            thresholds_m: &[1.0, 5.0],
            topology: &Topology::default(),
        })
        .expect("map png");
        assert!(decode(&pic).0 > 500);
    }

    #[test]
    fn the_scale_runs_from_dark_to_bright() {
        let s = LogScale {
            lo_m: 0.1,
            hi_m: 100.0,
        };
        let (a, b) = (s.rgb(Some(0.1)), s.rgb(Some(100.0)));
        assert!(u32::from(a[1]) < u32::from(b[1]));
        assert_eq!(s.rgb(None), SINGULAR_RGB);
    }
}
