//! `beamfix plan coverage | cost | optimize`: arguments and the file I/O around
//! the pure planning core.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use nalgebra::Vector2;
use serde_json::json;

use super::cost::{self, CostModel};
use super::grid::{coverage_map, ActiveSet, Assumptions, CoverageMap, Grid};
use super::optimize::{self, Problem, Proof, Sites};
use super::plot::{self, MapPicture, Series};
use super::topology::topology;
use super::{export, PlanError};
use crate::config::Config;
use crate::evaluate::trio_experiment;
use crate::sim::Scenario;

#[derive(Debug, Subcommand)]
pub enum PlanCommand {
    /// The coverage map: predicted error per cell (PNG, CSV, GeoJSON).
    Coverage(CoverageArgs),
    /// The expenditure model's breakdown for the config's network.
    Cost(CostArgs),
    /// The cheapest sensor set that keeps the error under a threshold.
    Optimize(OptimizeArgs),
}

#[derive(Debug, Args)]
pub struct CoverageArgs {
    /// Network config (or scenario) file; the embedded default when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Annotated PNG map.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub csv: Option<PathBuf>,
    #[arg(long)]
    pub geojson: Option<PathBuf>,
    /// Cells along the longer side (overrides `plan.grid_cells`).
    #[arg(long)]
    pub cells: Option<usize>,
    /// Only these sensor ids are on (comma-separated); all when omitted.
    #[arg(long)]
    pub sensors: Option<String>,
    /// Also compute the paper's predicted error per cell (CSV column; slow).
    #[arg(long)]
    pub paper: bool,
    /// Worker threads for the map.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

#[derive(Debug, Args)]
pub struct CostArgs {
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Number of sensors (the config's network when omitted).
    #[arg(long)]
    pub sensors: Option<usize>,
}

#[derive(Debug, Args)]
pub struct OptimizeArgs {
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The threshold Omega on the CRLB DRMS, metres.
    #[arg(long)]
    pub threshold_m: f64,
    /// Positions to serve: truth NDJSON (`beamfix simulate --truth`); the
    /// scenario's vessel tracks when omitted.
    #[arg(long)]
    pub track: Option<PathBuf>,
    /// Instead of per-position sets: the cheapest subset of the sites serving this
    /// share of the grid's cells (0 to 1).
    #[arg(long)]
    pub coverage_share: Option<f64>,
    /// JSON report.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Directory for the pictures (per-vessel line graphs, the optimised map).
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

fn load(path: Option<&Path>) -> Result<(Config, Option<Scenario>)> {
    match path {
        None => Ok((
            Config::embedded_default()?,
            Scenario::from_toml(crate::config::EMBEDDED_DEFAULT).ok(),
        )),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let cfg =
                Config::from_toml(&text).with_context(|| format!("config {}", p.display()))?;
            Ok((cfg, Scenario::from_toml(&text).ok()))
        }
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

fn parse_ids(cfg: &Config, ids: &str) -> Result<Vec<usize>> {
    ids.split(',')
        .map(|id| {
            cfg.network
                .index_of(id.trim())
                .map(|s| s.get())
                .with_context(|| format!("no sensor {id:?} in the network"))
        })
        .collect()
}

/// The map of a set of sensors of `cfg` on the config's grid.
pub fn map_for(
    cfg: &Config,
    active: &[usize],
    cells: usize,
    paper: bool,
    threads: usize,
) -> Result<CoverageMap, PlanError> {
    let set = ActiveSet::from_config(cfg, Some(active));
    let grid = Grid::around(&cfg.network.positions_m, cfg.plan.plan.margin_m, cells)?;
    coverage_map(
        grid,
        &set,
        &Assumptions::from_config(cfg),
        paper.then_some(&cfg.solver),
        threads,
    )
}

/// The annotated PNG of a map of `active` sensors.
pub fn map_png(
    cfg: &Config,
    map: &CoverageMap,
    active: &[usize],
    title: String,
) -> Result<Vec<u8>, PlanError> {
    let set = ActiveSet::from_config(cfg, Some(active));
    plot::coverage_png(&MapPicture {
        map,
        net: &cfg.network,
        active,
        title,
        thresholds_m: &cfg.plan.plan.thresholds_m,
        topology: &topology(&set.positions_m),
    })
}

pub fn run(cmd: &PlanCommand) -> Result<()> {
    match cmd {
        PlanCommand::Coverage(a) => coverage(a),
        PlanCommand::Cost(a) => {
            let (cfg, _) = load(a.config.as_deref())?;
            let n = a.sensors.unwrap_or(cfg.network.len());
            print!("{}", cost::report(&CostModel::new(&cfg.plan.cost), n));
            Ok(())
        }
        PlanCommand::Optimize(a) => optimize_cmd(a),
    }
}

fn coverage(a: &CoverageArgs) -> Result<()> {
    let (cfg, _) = load(a.config.as_deref())?;
    let active = match &a.sensors {
        Some(ids) => parse_ids(&cfg, ids)?,
        None => (0..cfg.network.len()).collect(),
    };
    let cells = a.cells.unwrap_or(cfg.plan.plan.grid_cells as usize);
    let started = Instant::now();
    let map = map_for(&cfg, &active, cells, a.paper, a.threads)?;
    let elapsed = started.elapsed();
    if let Some(note) =
        super::topology::collinear_note(&ActiveSet::from_config(&cfg, Some(&active)).positions_m)
    {
        println!("note: {note}");
    }
    let ids: Vec<&str> = active
        .iter()
        .map(|&i| cfg.network.ids[i].as_str())
        .collect();
    let title = format!("{}: CRLB DRMS, sensors {}", cfg.network.name, ids.join(" "));
    write(&a.out, &map_png(&cfg, &map, &active, title)?)?;
    if let Some(p) = &a.csv {
        write(p, export::csv(&map, &cfg.network).as_bytes())?;
    }
    if let Some(p) = &a.geojson {
        let v = export::geojson(&map, &cfg.network, &cfg.plan.plan.thresholds_m, &active);
        write(p, serde_json::to_string(&v)?.as_bytes())?;
    }
    println!(
        "{} x {} cells of {:.2} m in {:.3} s; share within {}",
        map.grid.nx,
        map.grid.ny,
        map.grid.cell_m,
        elapsed.as_secs_f64(),
        cfg.plan
            .plan
            .thresholds_m
            .iter()
            .map(|t| format!("{t} m: {:.1} %", 100.0 * map.share_within(*t)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Positions to serve, by vessel: (name, positions in local metres, seconds
/// between positions).
type Demand = Vec<(String, Vec<Vector2<f64>>, f64)>;

fn demand(cfg: &Config, scenario: Option<&Scenario>, track: Option<&Path>) -> Result<Demand> {
    let per = cfg.plan.plan.positions_per_vessel;
    if let Some(path) = track {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut by: std::collections::BTreeMap<String, Vec<(i64, Vector2<f64>)>> =
            std::collections::BTreeMap::new();
        for (n, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let v: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("{}:{}: not JSON", path.display(), n + 1))?;
            let (Some(e), Some(lat), Some(lon), Some(t)) = (
                v["emitter"].as_str(),
                v["lat"].as_f64(),
                v["lon"].as_f64(),
                v["t_ns"].as_i64(),
            ) else {
                anyhow::bail!(
                    "{}:{}: needs emitter, lat, lon, t_ns",
                    path.display(),
                    n + 1
                );
            };
            by.entry(e.to_owned())
                .or_default()
                .push((t, cfg.network.to_local(lat, lon)?));
        }
        return Ok(by
            .into_iter()
            .map(|(name, mut pts)| {
                pts.sort_by_key(|p| p.0);
                let step = (pts.len() / per).max(1);
                let picked: Vec<(i64, Vector2<f64>)> = pts.iter().step_by(step).copied().collect();
                let dt = if picked.len() > 1 {
                    (picked[picked.len() - 1].0 - picked[0].0) as f64
                        / 1e9
                        / (picked.len() - 1) as f64
                } else {
                    cfg.plan.plan.period_s
                };
                (name, picked.into_iter().map(|p| p.1).collect(), dt)
            })
            .collect());
    }
    let Some(sc) = scenario else {
        anyhow::bail!("no --track and the config has no [[vessels]] to take positions from");
    };
    Ok(sc
        .vessels
        .iter()
        .map(|v| {
            let name = if v.name.is_empty() {
                v.emitter.as_str().to_owned()
            } else {
                v.name.clone()
            };
            if v.waypoints_m.len() < 2 {
                return (name, vec![v.waypoints_m[0]], sc.simulation.duration_s);
            }
            let len = v.track.length_m();
            let pts = (0..per)
                .map(|k| {
                    let s = len * (k as f64 + 0.5) / per as f64;
                    v.track.state(s / v.track.speed_mps()).position_m
                })
                .collect();
            (name, pts, len / v.track.speed_mps() / per as f64)
        })
        .collect())
}

fn optimize_cmd(a: &OptimizeArgs) -> Result<()> {
    let (cfg, scenario) = load(a.config.as_deref())?;
    let started = Instant::now();
    let (report, summary, pictures) = match a.coverage_share {
        Some(share) => region(&cfg, a.threshold_m, share)?,
        None => {
            let d = demand(&cfg, scenario.as_ref(), a.track.as_deref())?;
            per_position(&cfg, a.threshold_m, &d)?
        }
    };
    let elapsed = started.elapsed().as_secs_f64();
    let mut report = report;
    report["elapsed_s"] = json!(elapsed);
    print!("{summary}");
    println!("(computed in {elapsed:.2} s)");
    if let Some(p) = &a.output {
        write(p, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    if let Some(dir) = &a.plots {
        for (name, bytes) in pictures {
            write(&dir.join(name), &bytes)?;
        }
    }
    Ok(())
}

type Pictures = Vec<(String, Vec<u8>)>;

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// Question 1 and 3: per position, the cheapest set meeting Omega, the schedule
/// op_i(t) and its cost against all sensors on; the best trio against all.
fn per_position(
    cfg: &Config,
    omega: f64,
    demand: &Demand,
) -> Result<(serde_json::Value, String, Pictures)> {
    let net = &cfg.network;
    let n = net.len();
    let a = Assumptions::from_config(cfg);
    let model = CostModel::new(&cfg.plan.cost);
    let sites = Sites {
        positions_m: net.positions_m.clone(),
        sigma_s: net.timing_sigma_s.clone(),
        // Per step every sensor costs the same to run: the cheapest set is the
        // smallest, ties broken by the lower error.
        cost_eur: vec![1.0; n],
    };
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "{}: cheapest active set per position for a CRLB DRMS <= {omega} m ({} sensors installed)",
        net.name, n
    );
    let mut vessels = Vec::new();
    let mut pictures = Vec::new();
    let (mut on_s, mut all_s) = (0.0, 0.0);
    let mut unreachable_total = 0;
    for (name, pts, dt) in demand {
        let mut rows = Vec::new();
        let (mut s_all, mut s_chosen, mut s_trio) = (Vec::new(), Vec::new(), Vec::new());
        let mut s_paper = Vec::new();
        for (k, p) in pts.iter().enumerate() {
            let pr = Problem::new(&sites, &[*p], &a, omega, 1.0)?;
            let all = pr.drms_m(0, pr.all());
            let chosen = match optimize::solve(&pr, cfg.plan.plan.exact_max_sites.max(n)) {
                Ok((c, _)) => Some(c),
                Err(PlanError::Unreachable { .. }) => None,
                Err(e) => return Err(e.into()),
            };
            let trio = trio_experiment(cfg, *p, net.timing_sigma_s[0]);
            let mask = chosen.map_or(pr.all(), |c| c.mask);
            let active = mask.count_ones() as f64;
            on_s += active * dt;
            all_s += n as f64 * dt;
            unreachable_total += usize::from(chosen.is_none());
            let ids: Vec<&str> = (0..n)
                .filter(|i| mask >> i & 1 == 1)
                .map(|i| net.ids[i].as_str())
                .collect();
            s_all.push(all);
            s_chosen.push(pr.drms_m(0, mask));
            s_trio.push(trio.map(|t| t.crlb_best_crlb_trio_m));
            s_paper.push(trio.map(|t| t.paper_all_m));
            rows.push(json!({
                "position": format!("P{}", k + 1),
                "lat_lon_deg": net.to_geodetic(*p).ok(),
                "meets_threshold": chosen.is_some(),
                "active": ids,
                "op": (0..n).map(|i| u8::from(mask >> i & 1 == 1)).collect::<Vec<_>>(),
                "crlb_drms_chosen_m": pr.drms_m(0, mask),
                "crlb_drms_all_m": all,
                "crlb_drms_best_trio_m": trio.map(|t| t.crlb_best_crlb_trio_m),
                "paper_drms_all_m": trio.map(|t| t.paper_all_m),
                "paper_drms_best_trio_m": trio.map(|t| t.paper_best_trio_m),
            }));
        }
        let met = rows.iter().filter(|r| r["meets_threshold"] == true).count();
        let mean_active = rows
            .iter()
            .map(|r| r["active"].as_array().map_or(0, Vec::len))
            .sum::<usize>() as f64
            / rows.len().max(1) as f64;
        let _ = writeln!(
            summary,
            "  {name}: {met}/{} positions meet {omega} m; {mean_active:.2} sensors on on average (of {n})",
            rows.len()
        );
        if pts.len() > 1 {
            let g = plot::error_graph_png(
                &format!("{name}: predicted error per position (Omega = {omega} m)"),
                &[
                    Series {
                        label: format!("all {n} sensors"),
                        values_m: s_all,
                        rgb: [31, 119, 180],
                    },
                    Series {
                        label: "cheapest set meeting Omega".into(),
                        values_m: s_chosen,
                        rgb: [44, 160, 44],
                    },
                    Series {
                        label: "best trio (CRLB)".into(),
                        values_m: s_trio,
                        rgb: [255, 127, 14],
                    },
                    Series {
                        label: format!("paper's figure, all {n}"),
                        values_m: s_paper,
                        rgb: [148, 103, 189],
                    },
                ],
                Some(omega),
            )?;
            pictures.push((format!("{}-errors.png", slug(name)), g));
        }
        vessels.push(json!({"vessel": name, "step_s": dt, "positions": rows}));
    }
    let horizon = model.horizon_s();
    let scale = if all_s > 0.0 {
        horizon * n as f64 / all_s
    } else {
        0.0
    };
    let chosen = model.expenditure(n, on_s * scale, horizon);
    let all_on = model.expenditure(n, n as f64 * horizon, horizon);
    let _ = writeln!(
        summary,
        "  operation over {:.0} days at this duty: {:.2} EUR with the schedule vs {:.2} EUR all on ({:.1} % saved); installation {:.0} EUR either way",
        cfg.plan.cost.horizon_days,
        chosen.operation_eur(),
        all_on.operation_eur(),
        100.0 * (1.0 - chosen.operation_eur() / all_on.operation_eur().max(1e-300)),
        all_on.installation_eur
    );
    if unreachable_total > 0 {
        let _ = writeln!(
            summary,
            "  {unreachable_total} positions cannot meet {omega} m even with every sensor on (all kept on there)"
        );
    }
    let report = json!({
        "question": "per_position",
        "network": net.name,
        "threshold_m": omega,
        "sensors": net.ids,
        "vessels": vessels,
        "operation_schedule_eur": chosen,
        "operation_all_on_eur": all_on,
        "sensor_seconds_on": on_s,
        "sensor_seconds_all_on": all_s,
        "unreachable_positions": unreachable_total,
    });
    Ok((report, summary, pictures))
}

/// Question 2: the cheapest subset of the sites serving `share` of the cells.
fn region(cfg: &Config, omega: f64, share: f64) -> Result<(serde_json::Value, String, Pictures)> {
    let net = &cfg.network;
    let n = net.len();
    let a = Assumptions::from_config(cfg);
    let model = CostModel::new(&cfg.plan.cost);
    let grid = Grid::around(
        &net.positions_m,
        cfg.plan.plan.margin_m,
        cfg.plan.plan.optimize_grid_cells as usize,
    )?;
    let cells = grid.centres();
    let sites = Sites {
        positions_m: net.positions_m.clone(),
        sigma_s: net.timing_sigma_s.clone(),
        cost_eur: vec![model.site_eur(); n],
    };
    let pr = Problem::new(&sites, &cells, &a, omega, share)?;
    let (choice, proof) = optimize::solve(&pr, cfg.plan.plan.exact_max_sites)?;
    let ids: Vec<&str> = choice
        .sites()
        .iter()
        .map(|&i| net.ids[i].as_str())
        .collect();
    let all_cost = sites.cost_eur.iter().sum::<f64>();
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "{}: cheapest subset of {n} sites with CRLB DRMS <= {omega} m on {:.0} % of {} cells",
        net.name,
        100.0 * share,
        cells.len()
    );
    let _ = writeln!(
        summary,
        "  {} sites: {} -> {:.1} % of cells served, {:.0} EUR over {:.0} days (all {n}: {:.0} EUR)",
        ids.len(),
        ids.join(" "),
        100.0 * choice.served as f64 / cells.len() as f64,
        choice.cost_eur,
        cfg.plan.cost.horizon_days,
        all_cost
    );
    match proof {
        Proof::Exact => {
            let _ = writeln!(summary, "  optimal (branch and bound over all subsets)");
        }
        Proof::Heuristic {
            lower_bound_eur,
            gap,
        } => {
            let _ = writeln!(
                summary,
                "  heuristic; proven lower bound {lower_bound_eur:.0} EUR: at most {:.1} % above optimal",
                100.0 * gap
            );
        }
    }
    let active = choice.sites();
    let map = map_for(cfg, &active, cfg.plan.plan.grid_cells as usize, false, 1)?;
    let png = map_png(
        cfg,
        &map,
        &active,
        format!(
            "{}: optimised set for {omega} m on {:.0} % ({})",
            net.name,
            100.0 * share,
            ids.join(" ")
        ),
    )?;
    let report = json!({
        "question": "region",
        "network": net.name,
        "threshold_m": omega,
        "required_share": share,
        "cells": cells.len(),
        "cell_m": grid.cell_m,
        "chosen_sites": ids,
        "served_cells": choice.served,
        "cost_eur": choice.cost_eur,
        "all_sites_cost_eur": all_cost,
        "site_cost_eur": model.site_eur(),
        "proof": proof,
    });
    Ok((
        report,
        summary,
        vec![("optimised-coverage.png".into(), png)],
    ))
}
