//! Live coverage: `GET /api/v1/coverage.png` (annotated, or `?plain=true` a bare
//! raster of one pixel per cell) and `GET /api/v1/coverage.geojson`, the map of
//! the predicted error for the sensors online now.
//!
//! The grid is that of the whole network (`[plan]`), so its extent does not move
//! when sensors go on or off; every PNG carries it in `X-Beamfix-Extent-Utm-M`.
//! Rendering runs on the blocking pool, one render at a time, and each picture
//! is cached by the set of sensors online.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use axum::extract::{Query, State};
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use tokio::sync::Semaphore;

use super::error::ApiError;
use super::AppState;
use crate::config::Config;
use crate::plan::grid::{coverage_map, ActiveSet, Assumptions, Grid};
use crate::plan::plot::{self, LogScale, MapPicture};
use crate::plan::topology::topology;
use crate::plan::{export, PlanError};

/// The header with the raster's outer edges: `e_min,n_min,e_max,n_max`, UTM
/// metres of the network's zone.
pub const EXTENT_HEADER: &str = "x-beamfix-extent-utm-m";

/// Pictures kept: one per (online set, kind); older ones are dropped first.
const CACHE_ENTRIES: usize = 12;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Annotated,
    Plain,
    GeoJson,
}

#[derive(Debug)]
struct Rendered {
    body: Vec<u8>,
    extent: String,
}

/// A cached picture's key: the sensors online and the kind of picture.
type Key = (Vec<usize>, Kind);

/// Rendered maps by online set, and the one-render-at-a-time permit.
#[derive(Debug)]
pub struct CoverageCache {
    /// With the tick of its last use, for dropping the oldest.
    entries: Mutex<HashMap<Key, (u64, Arc<Rendered>)>>,
    render_slot: Semaphore,
    renders: AtomicU64,
    tick: AtomicU64,
}

impl Default for CoverageCache {
    fn default() -> Self {
        Self {
            entries: Mutex::new(HashMap::new()),
            render_slot: Semaphore::new(1),
            renders: AtomicU64::new(0),
            tick: AtomicU64::new(0),
        }
    }
}

impl CoverageCache {
    /// Maps rendered so far (the rest were served from the cache).
    #[must_use]
    pub fn renders(&self) -> u64 {
        self.renders.load(Ordering::Relaxed)
    }

    fn get(&self, key: &Key) -> Option<Arc<Rendered>> {
        let tick = self.tick.fetch_add(1, Ordering::Relaxed);
        let mut e = self
            .entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        e.get_mut(key).map(|(t, r)| {
            *t = tick;
            r.clone()
        })
    }

    fn put(&self, key: Key, r: Arc<Rendered>) {
        let tick = self.tick.fetch_add(1, Ordering::Relaxed);
        let mut e = self
            .entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if e.len() >= CACHE_ENTRIES {
            if let Some(oldest) = e
                .iter()
                .min_by_key(|(_, (t, _))| *t)
                .map(|(k, _)| k.clone())
            {
                e.remove(&oldest);
            }
        }
        e.insert(key, (tick, r));
    }
}

#[derive(Debug, Default, Deserialize)]
pub struct CoverageQuery {
    /// A bare raster (no axes, legend or margin) covering exactly the grid.
    #[serde(default)]
    pub plain: bool,
}

fn render(cfg: &Config, online: &[usize], kind: Kind) -> Result<Rendered, PlanError> {
    let net = &cfg.network;
    let grid = Grid::around(
        &net.positions_m,
        cfg.plan.plan.margin_m,
        cfg.plan.plan.grid_cells as usize,
    )?;
    let set = ActiveSet::from_config(cfg, Some(online));
    let map = coverage_map(grid, &set, &Assumptions::from_config(cfg), None, 1)?;
    let (lo, hi) = (net.to_utm(grid.min_m), net.to_utm(grid.max_m()));
    let extent = format!("{:.3},{:.3},{:.3},{:.3}", lo.x, lo.y, hi.x, hi.y);
    let body = match kind {
        Kind::Plain => plot::plain_raster(&map, &LogScale::for_map(&map))?,
        Kind::Annotated => {
            let ids: Vec<&str> = online.iter().map(|&i| net.ids[i].as_str()).collect();
            plot::coverage_png(&MapPicture {
                map: &map,
                net,
                active: online,
                title: format!("{}: CRLB DRMS, online {}", net.name, ids.join(" ")),
                thresholds_m: &cfg.plan.plan.thresholds_m,
                topology: &topology(&set.positions_m),
            })?
        }
        Kind::GeoJson => serde_json::to_vec(&export::geojson(
            &map,
            net,
            &cfg.plan.plan.thresholds_m,
            online,
        ))
        .map_err(|e| PlanError::Picture(e.to_string()))?,
    };
    Ok(Rendered { body, extent })
}

fn unavailable(e: &PlanError) -> ApiError {
    ApiError::Unavailable(match e {
        PlanError::TooFewSensors { .. } => "fewer than three sensors online: no coverage",
        _ => "the coverage map could not be rendered",
    })
}

async fn rendered(state: &AppState, kind: Kind) -> Result<Arc<Rendered>, ApiError> {
    let snap = state.snapshots.latest();
    let online: Vec<usize> = snap
        .sensors
        .iter()
        // Online and trusted: a sensor the integrity monitor excludes gives no
        // fixes, so it gives no coverage either.
        .filter(|s| s.online && s.health.state != crate::integrity::HealthState::Excluded)
        .map(|s| s.sensor.get())
        .collect();
    let cache = state.views.coverage();
    let key = (online, kind);
    if let Some(r) = cache.get(&key) {
        return Ok(r);
    }
    let _permit = cache
        .render_slot
        .acquire()
        .await
        .map_err(|_| ApiError::Unavailable("shutting down"))?;
    // Another request may have rendered it while this one waited.
    if let Some(r) = cache.get(&key) {
        return Ok(r);
    }
    let config = state.views.config().clone();
    let online = key.0.clone();
    let out = tokio::task::spawn_blocking(move || render(&config, &online, kind))
        .await
        .map_err(|_| ApiError::Unavailable("the coverage renderer failed"))?;
    let r = Arc::new(out.map_err(|e| unavailable(&e))?);
    cache.renders.fetch_add(1, Ordering::Relaxed);
    cache.put(key, r.clone());
    Ok(r)
}

pub async fn coverage_png(
    State(state): State<AppState>,
    Query(q): Query<CoverageQuery>,
) -> Result<Response, ApiError> {
    let kind = if q.plain {
        Kind::Plain
    } else {
        Kind::Annotated
    };
    let r = rendered(&state, kind).await?;
    let extent = HeaderValue::from_str(&r.extent)
        .map_err(|_| ApiError::Unavailable("the coverage map could not be rendered"))?;
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static("image/png")),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            (header::HeaderName::from_static(EXTENT_HEADER), extent),
        ],
        r.body.clone(),
    )
        .into_response())
}

pub async fn coverage_geojson(State(state): State<AppState>) -> Result<Response, ApiError> {
    let r = rendered(&state, Kind::GeoJson).await?;
    Ok((
        [(header::CONTENT_TYPE, "application/geo+json")],
        r.body.clone(),
    )
        .into_response())
}
