//! The accuracy benchmark: Monte Carlo runs of the whole pipeline (simulator ->
//! grouping -> solver) against the Cramér–Rao bound of each window, for both
//! methods, and the paper's best-trio-of-six experiment.
//!
//! Deterministic for a given seed. `beamfix bench accuracy` prints a Markdown
//! report (docs/accuracy.md is its output).

use std::fmt::Write as _;
use std::path::PathBuf;

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{Config, Method, RawConfig, RawSensor};
use crate::model::EmitterId;
use crate::pipeline::{Output, Pipeline};
use crate::sim::track::Track;
use crate::sim::{Scenario, Simulation, Vessel};
use crate::solver::geometry::{drms, mahalanobis2, CHI2_2DOF_95};
use crate::solver::wls::{self, Model};
use crate::solver::{paper, FitMotion, Observation, Window};

/// The campaign scenarios, compiled in so the benchmark needs no files.
pub const RHINE: &str = include_str!("../config/scenarios/rhine.toml");
pub const FORGGENSEE: &str = include_str!("../config/scenarios/forggensee.toml");

/// Rotation period of every benchmark radar, seconds (25 rpm).
pub const BENCH_PERIOD_S: f64 = 2.4;
/// Speed and turn rate of the moving cases.
pub const MOVING_SPEED_MPS: f64 = 5.0;
pub const MOVING_TURN_RATE_DEG_S: f64 = 3.0;

#[derive(Debug, Clone, clap::Args)]
pub struct AccuracyArgs {
    /// Rotations simulated per static or turning position.
    #[arg(long, default_value_t = 150)]
    pub rotations: u32,
    /// Static positions sampled along each scenario vessel's track.
    #[arg(long, default_value_t = 10)]
    pub positions_per_vessel: usize,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Write the Markdown report here as well as to standard output.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Only the timing sigma 100 us (a quick look).
    #[arg(long)]
    pub quick: bool,
}

/// How the vessel moves in a case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    Static,
    /// The scenario's tracks at 5 m/s with 3 deg/s turns at the waypoints.
    Moving,
    /// A circle at 5 m/s and a constant 3 deg/s rate of turn.
    Turning,
}

impl Motion {
    fn label(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::Moving => "moving",
            Self::Turning => "turning",
        }
    }
}

/// One benchmark case.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    pub sigma_s: f64,
    pub motion: Motion,
    pub period_known: bool,
    pub method: Method,
}

/// Statistics of one case over many fixes.
#[derive(Debug, Clone, Default)]
pub struct CaseStats {
    pub fixes: usize,
    pub nofixes: usize,
    pub sum_err2: f64,
    pub sum_crlb: f64,
    pub inside95: usize,
    pub under: [usize; 4],
    /// Per position (or track): (sum err^2, sum crlb trace, n).
    pub groups: Vec<(f64, f64, usize)>,
}

pub const THRESHOLDS_M: [f64; 4] = [1.0, 5.0, 10.0, 50.0];

impl CaseStats {
    #[must_use]
    pub fn rms_m(&self) -> f64 {
        (self.sum_err2 / self.fixes.max(1) as f64).sqrt()
    }
    #[must_use]
    pub fn crlb_m(&self) -> f64 {
        (self.sum_crlb / self.fixes.max(1) as f64).sqrt()
    }
    /// Median over positions of RMS / CRLB.
    #[must_use]
    pub fn median_ratio(&self) -> f64 {
        let mut r: Vec<f64> = self
            .groups
            .iter()
            .filter(|g| g.2 > 0 && g.1 > 0.0)
            .map(|g| (g.0 / g.1).sqrt())
            .collect();
        if r.is_empty() {
            return f64::NAN;
        }
        r.sort_by(f64::total_cmp);
        let n = r.len();
        if n % 2 == 1 {
            r[n / 2]
        } else {
            0.5 * (r[n / 2 - 1] + r[n / 2])
        }
    }
    #[must_use]
    pub fn coverage95(&self) -> f64 {
        self.inside95 as f64 / self.fixes.max(1) as f64
    }
    fn share_under(&self, i: usize) -> f64 {
        self.under[i] as f64 / self.fixes.max(1) as f64
    }
}

/// A network to benchmark on, with the positions and tracks to use.
#[derive(Debug, Clone)]
pub struct Layout {
    pub name: String,
    pub config: Config,
    /// Static (and turning-circle) positions, local metres.
    pub positions_m: Vec<Vector2<f64>>,
    /// Tracks for the moving case: (waypoints, looped).
    pub tracks: Vec<(Vec<Vector2<f64>>, bool)>,
}

impl Layout {
    /// A campaign scenario's network, with positions sampled along its tracks.
    pub fn from_scenario(name: &str, toml_text: &str, per_vessel: usize) -> anyhow::Result<Self> {
        let sc = Scenario::from_toml(toml_text)?;
        let mut positions_m = Vec::new();
        let mut tracks = Vec::new();
        for v in &sc.vessels {
            if v.waypoints_m.len() < 2 {
                positions_m.push(v.waypoints_m[0]);
                continue;
            }
            let len = v.track.length_m();
            for k in 0..per_vessel {
                let s = len * (k as f64 + 0.5) / per_vessel as f64;
                positions_m.push(v.track.state(s / v.track.speed_mps()).position_m);
            }
            tracks.push((v.waypoints_m.clone(), v.looped));
        }
        Ok(Self {
            name: name.to_owned(),
            config: sc.config,
            positions_m,
            tracks,
        })
    }

    /// Five sensors 300 m apart on a straight east-west shore; positions in front
    /// of it, and a moving track parallel to it.
    pub fn collinear(per_vessel: usize) -> anyhow::Result<Self> {
        let base = Config::embedded_default()?;
        let frame = &base.network.frame;
        let origin = base.network.origin_m;
        let mut sensors = Vec::new();
        for i in 0..5 {
            let local = Vector2::new(-600.0 + 300.0 * f64::from(i), -400.0);
            let (lat, lon) = frame.to_geodetic(origin.x + local.x, origin.y + local.y)?;
            sensors.push(RawSensor {
                id: format!("C{}", i + 1),
                lat,
                lon,
                timing_sigma_s: None,
            });
        }
        let raw = RawConfig {
            network: crate::config::RawNetwork {
                name: "collinear shore".into(),
                utm_zone: None,
            },
            radar: crate::config::RawRadar {
                timing_sigma_s: 1e-4,
                rotation: crate::config::Rotation::Clockwise,
                period_s: None,
                period_min_s: 1.0,
                period_max_s: 4.0,
            },
            grouping: crate::config::RawGrouping::default(),
            solver: crate::config::RawSolver::default(),
            sensors,
        };
        let config = Config::validate(raw)?;
        // The sensors' centroid is the new origin: the shore is y = 0.
        let positions_m = (0..per_vessel.max(2))
            .map(|k| {
                let f = k as f64 / (per_vessel.max(2) - 1) as f64;
                Vector2::new(
                    -700.0 + 1400.0 * f,
                    150.0 + 850.0 * ((k * 7) % 5) as f64 / 4.0,
                )
            })
            .collect();
        let tracks = vec![(
            vec![
                Vector2::new(-900.0, 350.0),
                Vector2::new(900.0, 350.0),
                Vector2::new(900.0, 650.0),
                Vector2::new(-900.0, 650.0),
            ],
            true,
        )];
        Ok(Self {
            name: "collinear".into(),
            config,
            positions_m,
            tracks,
        })
    }
}

fn case_config(layout: &Layout, case: &Case) -> Config {
    let mut cfg = layout.config.clone();
    cfg.radar.timing_sigma_s = case.sigma_s;
    cfg.network.timing_sigma_s = vec![case.sigma_s; cfg.network.len()];
    cfg.radar.known_period_s = case.period_known.then_some(BENCH_PERIOD_S);
    cfg.solver.method = case.method;
    cfg
}

fn scenario_for(
    cfg: &Config,
    vessels: Vec<Vessel>,
    duration_s: f64,
    seed: u64,
    sigma_s: f64,
) -> Scenario {
    Scenario {
        simulation: Simulation {
            start_ns: 1_700_000_000_000_000_000,
            duration_s,
            seed,
            timing_sigma_s: vec![sigma_s; cfg.network.len()],
            propagation_delay: true,
            missed_detection_prob: 0.0,
            spurious_rate_hz: 0.0,
            clock_offsets_s: vec![0.0; cfg.network.len()],
        },
        config: cfg.clone(),
        vessels,
    }
}

fn vessel(track: Track) -> Vessel {
    Vessel {
        emitter: EmitterId::new("E-BENCH"),
        name: String::new(),
        period_s: BENCH_PERIOD_S,
        period_jitter_s: 0.0,
        track,
        start_offset_s: 0.0,
        waypoints_m: Vec::new(),
        looped: false,
    }
}

/// Runs one simulated vessel through the pipeline and accumulates its fixes.
fn run_one(sc: &Scenario, case: &Case, stats: &mut CaseStats) {
    let out = sc.run();
    let mut pipeline = Pipeline::new(sc.config.clone(), case.method);
    let v = &sc.vessels[0];
    let mut group = (0.0, 0.0, 0);
    for hit in &out.hits {
        match pipeline.push(hit) {
            Ok(Output::Fix(fix)) => {
                let truth = v.state_at(sc.simulation.start_ns, fix.t_ns);
                let err = fix.solution.position_m - truth.position_m;
                let used: Vec<Observation> = pipeline
                    .last_window()
                    .iter()
                    .enumerate()
                    // The window's hits the estimate kept: the paper's method reads
                    // only the newest rotation, but the bound is that of every hit
                    // it was offered.
                    .filter(|(i, _)| !fix.solution.excluded.contains(i))
                    .map(|(_, o)| *o)
                    .collect();
                // The bound for a static vessel at the true position with these
                // hits; the period estimated unless the case knows it.
                let effective_period = BENCH_PERIOD_S
                    / (1.0 + truth.turn_rate_rad_s * BENCH_PERIOD_S / std::f64::consts::TAU);
                let bound = wls::crlb(
                    &used,
                    truth.position_m,
                    Vector2::zeros(),
                    effective_period,
                    Model {
                        motion: FitMotion::Static,
                        period_known: case.period_known,
                        rate_prior: None,
                    },
                );
                let Some(bound) = bound else { continue };
                let e2 = err.norm_squared();
                let c = drms(&bound).powi(2);
                stats.fixes += 1;
                stats.sum_err2 += e2;
                stats.sum_crlb += c;
                group.0 += e2;
                group.1 += c;
                group.2 += 1;
                if mahalanobis2(err, &fix.solution.covariance_m2).is_some_and(|m| m <= CHI2_2DOF_95)
                {
                    stats.inside95 += 1;
                }
                for (i, t) in THRESHOLDS_M.iter().enumerate() {
                    if e2.sqrt() < *t {
                        stats.under[i] += 1;
                    }
                }
            }
            Ok(Output::NoFix(_)) => stats.nofixes += 1,
            _ => {}
        }
    }
    stats.groups.push(group);
}

/// Runs every position or track of a layout for one case.
pub fn run_case(layout: &Layout, case: &Case, rotations: u32, seed: u64) -> CaseStats {
    let cfg = case_config(layout, case);
    let mut stats = CaseStats::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let duration = (f64::from(rotations) + 2.5) * BENCH_PERIOD_S;
    match case.motion {
        Motion::Static => {
            for p in &layout.positions_m {
                let heading = rng.random::<f64>() * std::f64::consts::TAU;
                let sc = scenario_for(
                    &cfg,
                    vec![vessel(Track::fixed(*p, heading))],
                    duration,
                    rng.random(),
                    case.sigma_s,
                );
                run_one(&sc, case, &mut stats);
            }
        }
        Motion::Turning => {
            for p in &layout.positions_m {
                let heading = rng.random::<f64>() * std::f64::consts::TAU;
                let Ok(track) = Track::circle(
                    *p,
                    heading,
                    MOVING_SPEED_MPS,
                    MOVING_TURN_RATE_DEG_S.to_radians(),
                ) else {
                    continue;
                };
                let sc = scenario_for(
                    &cfg,
                    vec![vessel(track)],
                    duration,
                    rng.random(),
                    case.sigma_s,
                );
                run_one(&sc, case, &mut stats);
            }
        }
        Motion::Moving => {
            for (pts, looped) in &layout.tracks {
                let Ok(track) = Track::through(
                    pts,
                    MOVING_SPEED_MPS,
                    MOVING_TURN_RATE_DEG_S.to_radians(),
                    *looped,
                ) else {
                    continue;
                };
                let duration = track.length_m() / MOVING_SPEED_MPS;
                let sc = scenario_for(
                    &cfg,
                    vec![vessel(track)],
                    duration,
                    rng.random(),
                    case.sigma_s,
                );
                run_one(&sc, case, &mut stats);
            }
        }
    }
    stats
}

/// The paper's experiment at one position: the best of every trio (by the
/// paper's own predicted error figure) against all sensors.
#[derive(Debug, Clone, Copy, Default)]
pub struct TrioResult {
    pub paper_all_m: f64,
    pub paper_best_trio_m: f64,
    pub crlb_all_m: f64,
    pub crlb_best_trio_m: f64,
    pub crlb_best_crlb_trio_m: f64,
}

/// Predicted errors (no noise drawn) at `p`: the paper's DRMS from its fused
/// covariance and the Cramér–Rao DRMS (two rotations, period estimated).
pub fn trio_experiment(cfg: &Config, p: Vector2<f64>, sigma_s: f64) -> Option<TrioResult> {
    let net = &cfg.network;
    let n = net.len();
    let sig = vec![sigma_s; n];
    let predict = |idx: &[usize]| -> Option<(f64, f64)> {
        let pos: Vec<Vector2<f64>> = idx.iter().map(|&i| net.positions_m[i]).collect();
        let s = &sig[..idx.len()];
        let obs = wls::synthetic_observations(&pos, s, p, BENCH_PERIOD_S, 2);
        let sweep_start = obs.len() - idx.len();
        let w = Window {
            obs: &obs,
            sweep_start,
            period_s: BENCH_PERIOD_S,
            period_known: false,
            hint: None,
            antenna_rate: None,
            want_antenna_sample: false,
        };
        let paper = paper::solve(&w, &cfg.solver).ok()?.drms_m();
        let crlb = drms(&wls::crlb_for_geometry(
            &pos,
            s,
            p,
            BENCH_PERIOD_S,
            2,
            false,
        )?);
        Some((paper, crlb))
    };
    let all: Vec<usize> = (0..n).collect();
    let (paper_all, crlb_all) = predict(&all)?;
    let mut best: Option<(f64, f64)> = None;
    let mut best_crlb = f64::INFINITY;
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                if let Some((pp, cc)) = predict(&[i, j, k]) {
                    if best.is_none_or(|b| pp < b.0) {
                        best = Some((pp, cc));
                    }
                    best_crlb = best_crlb.min(cc);
                }
            }
        }
    }
    let (paper_best, crlb_of_best) = best?;
    Some(TrioResult {
        paper_all_m: paper_all,
        paper_best_trio_m: paper_best,
        crlb_all_m: crlb_all,
        crlb_best_trio_m: crlb_of_best,
        crlb_best_crlb_trio_m: best_crlb,
    })
}

fn fmt_sigma(s: f64) -> String {
    if s < 1e-3 {
        format!("{:.0} us", s * 1e6)
    } else {
        format!("{:.0} ms", s * 1e3)
    }
}

/// Runs the whole benchmark and renders the report.
pub fn accuracy_report(args: &AccuracyArgs) -> anyhow::Result<String> {
    let layouts = vec![
        Layout::from_scenario("rhine", RHINE, args.positions_per_vessel)?,
        Layout::from_scenario("forggensee", FORGGENSEE, args.positions_per_vessel)?,
        Layout::collinear(args.positions_per_vessel)?,
    ];
    let sigmas: &[f64] = if args.quick {
        &[1e-4]
    } else {
        &[1e-5, 1e-4, 1e-3]
    };
    let mut md = String::new();
    let _ = writeln!(md, "| layout | sigma_t | motion | period | method | fixes | no-fix | RMS m | CRLB m | RMS/CRLB median | RMS/CRLB pooled | in 95 % ellipse | <1 m | <5 m | <10 m | <50 m |");
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for layout in &layouts {
        for &sigma_s in sigmas {
            for motion in [Motion::Static, Motion::Moving, Motion::Turning] {
                for period_known in [false, true] {
                    for method in [Method::Wls, Method::Paper, Method::PaperPrinted] {
                        let case = Case {
                            sigma_s,
                            motion,
                            period_known,
                            method,
                        };
                        let s = run_case(layout, &case, args.rotations, args.seed);
                        let _ = writeln!(
                            md,
                            "| {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} % | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
                            layout.name,
                            fmt_sigma(sigma_s),
                            motion.label(),
                            if period_known { "known" } else { "estimated" },
                            method.as_str(),
                            s.fixes,
                            s.nofixes,
                            s.rms_m(),
                            s.crlb_m(),
                            s.median_ratio(),
                            s.rms_m() / s.crlb_m(),
                            100.0 * s.coverage95(),
                            100.0 * s.share_under(0),
                            100.0 * s.share_under(1),
                            100.0 * s.share_under(2),
                            100.0 * s.share_under(3),
                        );
                        eprintln!(
                            "{} {} {} {} {}: rms {:.3} crlb {:.3} ratio {:.3} cov {:.3} nofix {}",
                            layout.name,
                            fmt_sigma(sigma_s),
                            motion.label(),
                            period_known,
                            method.as_str(),
                            s.rms_m(),
                            s.crlb_m(),
                            s.median_ratio(),
                            s.coverage95(),
                            s.nofixes
                        );
                    }
                }
            }
        }
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "Best trio of six (the paper's experiment), sigma_t = 100 us, two rotations, period estimated; mean over positions:");
    let _ = writeln!(md);
    let _ = writeln!(md, "| layout | positions | paper figure, all six m | paper figure, best trio m | CRLB all six m | CRLB of the paper's best trio m | CRLB of the best trio m |");
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|");
    for layout in &layouts[..2] {
        let mut acc = TrioResult::default();
        let mut n = 0;
        for p in &layout.positions_m {
            if let Some(r) = trio_experiment(&layout.config, *p, 1e-4) {
                acc.paper_all_m += r.paper_all_m;
                acc.paper_best_trio_m += r.paper_best_trio_m;
                acc.crlb_all_m += r.crlb_all_m;
                acc.crlb_best_trio_m += r.crlb_best_trio_m;
                acc.crlb_best_crlb_trio_m += r.crlb_best_crlb_trio_m;
                n += 1;
            }
        }
        let k = n.max(1) as f64;
        let _ = writeln!(
            md,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            layout.name,
            n,
            acc.paper_all_m / k,
            acc.paper_best_trio_m / k,
            acc.crlb_all_m / k,
            acc.crlb_best_trio_m / k,
            acc.crlb_best_crlb_trio_m / k
        );
    }
    Ok(md)
}

pub fn run_accuracy(args: &AccuracyArgs) -> anyhow::Result<()> {
    let md = accuracy_report(args)?;
    println!("{md}");
    if let Some(path) = &args.output {
        std::fs::write(path, &md)?;
    }
    Ok(())
}

/// A steady-state window of a vessel on `track` in the embedded Rhine network
/// (sigma_t = 100 us, no misses), the last with every sensor twice, and the fix
/// the pipeline made from it: the input of the solver's speed benchmarks.
///
/// # Panics
/// If two minutes of simulated hits give no full window (a track that leaves the
/// network).
#[must_use]
pub fn steady_window(track: Track) -> (Config, Vec<Observation>, crate::pipeline::Fix) {
    let config = Config::embedded_default().expect("embedded config");
    let n = config.network.len();
    let sc = scenario_for(&config, vec![vessel(track)], 120.0, 11, 1e-4);
    let mut pipeline = Pipeline::new(config.clone(), Method::Wls);
    let mut last = None;
    for h in sc.run().hits {
        if let Ok(Output::Fix(f)) = pipeline.push(&h) {
            if pipeline.last_window().len() == 2 * n {
                last = Some((pipeline.last_window().to_vec(), f));
            }
        }
    }
    let (obs, fix) = last.expect("a full window");
    (config, obs, fix)
}
