//! Properties of the estimators on synthetic windows: noiseless round trips,
//! degenerate geometry as a value, the bound's behaviour.

use beamfix::config::{Method, MotionModel, SolverConfig};
use beamfix::solver::wls::{self, crlb_for_geometry};
use beamfix::solver::{paper, Observation, SolveError, Window};
use nalgebra::Vector2;
use proptest::prelude::*;

fn solver_config() -> SolverConfig {
    SolverConfig::new(Method::Wls, MotionModel::Auto, 1e4, 1e3, 1e-3, 2)
}

/// Noiseless hits of a static vessel over `rotations`, times relative to their
/// mean, beam north at `phase_s`.
fn window_obs(
    sensors: &[Vector2<f64>],
    v: Vector2<f64>,
    period_s: f64,
    rotations: u32,
    phase_s: f64,
) -> Vec<Observation> {
    let sigmas = vec![1e-4; sensors.len()];
    let mut obs = wls::synthetic_observations(sensors, &sigmas, v, period_s, rotations);
    // The propagation delay the least-squares model includes.
    for o in &mut obs {
        o.t_s += phase_s + (o.pos_m - v).norm() / beamfix::sim::SPEED_OF_LIGHT_MPS;
    }
    let mean = obs.iter().map(|o| o.t_s).sum::<f64>() / obs.len() as f64;
    for o in &mut obs {
        o.t_s -= mean;
    }
    obs
}

/// Sensors on a ring of radius 1 km with random angular jitter: never collinear.
fn layout(n: usize, jitter: &[f64]) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * (i as f64 + 0.35 * jitter[i]) / n as f64;
            Vector2::new(1000.0 * a.sin(), 1000.0 * a.cos())
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn noiseless_round_trip_recovers_the_position_to_a_micrometre(
        // Up to 12 sensors: beyond the paper method's 8 held inline.
        n in 4usize..13,
        jitter in proptest::collection::vec(-1.0f64..1.0, 12),
        r in 0.0f64..600.0,
        bearing in 0.0f64..std::f64::consts::TAU,
        period_s in 1.2f64..3.0,
        phase in 0.0f64..1.0,
    ) {
        let sensors = layout(n, &jitter);
        let v = Vector2::new(r * bearing.sin(), r * bearing.cos());
        let obs = window_obs(&sensors, v, period_s, 2, phase * period_s);
        let w = Window {
            obs: &obs,
            sweep_start: obs.len() - n,
            period_s: period_s * 1.001,
            period_known: false,
            hint: None,
            antenna_rate: None,
            want_antenna_sample: false,
        };
        let s = wls::solve(&w, &solver_config()).expect("wls solves");
        prop_assert!((s.position_m - v).norm() < 1e-6, "wls error {}", (s.position_m - v).norm());
        prop_assert!((s.period_s - period_s).abs() < 1e-9);
        // The paper's method ignores the propagation delay: give it none.
        let obs = window_obs(&sensors, v, period_s, 2, phase * period_s)
            .into_iter()
            .map(|o| Observation { t_s: o.t_s - (o.pos_m - v).norm() / beamfix::sim::SPEED_OF_LIGHT_MPS, ..o })
            .collect::<Vec<_>>();
        let w = Window { obs: &obs, period_known: true, period_s, ..w };
        let p = paper::solve(&w, &solver_config()).expect("paper solves");
        prop_assert!((p.position_m - v).norm() < 1e-6, "paper error {}", (p.position_m - v).norm());
    }
}

/// Both methods give a typed degenerate result, with finite figures, for the
/// window of `obs` whose last `newest` hits are the newest rotation.
fn both_methods_report_degenerate(obs: &[Observation], newest: usize) {
    let w = Window {
        obs,
        sweep_start: obs.len() - newest,
        period_s: 2.4,
        period_known: false,
        hint: None,
        antenna_rate: None,
        want_antenna_sample: false,
    };
    for result in [
        wls::solve(&w, &solver_config()),
        paper::solve(&w, &solver_config()),
    ] {
        match result {
            Err(SolveError::DegenerateGeometry { hdop }) => assert!(hdop.is_finite()),
            Err(SolveError::DrmsOverLimit { drms_m, .. }) => assert!(drms_m.is_finite()),
            other => panic!("expected a degenerate result, got {other:?}"),
        }
    }
}

#[test]
fn a_vessel_on_the_line_of_collinear_sensors_is_reported_degenerate() {
    let sensors: Vec<Vector2<f64>> = (0..4)
        .map(|i| Vector2::new(300.0 * f64::from(i), 0.0))
        .collect();
    let v = Vector2::new(1500.0, 0.0);
    let obs = window_obs(&sensors, v, 2.4, 2, 0.3);
    both_methods_report_degenerate(&obs, 4);
}

#[test]
fn a_vessel_on_the_danger_circle_of_three_sensors_is_reported_degenerate() {
    // Three sensors on a circle of radius 500 m; the vessel on the same circle.
    let on_circle = |deg: f64| {
        Vector2::new(
            500.0 * deg.to_radians().sin(),
            500.0 * deg.to_radians().cos(),
        )
    };
    let sensors = vec![on_circle(0.0), on_circle(100.0), on_circle(220.0)];
    let v = on_circle(300.0);
    let obs = window_obs(&sensors, v, 2.4, 2, 0.1);
    both_methods_report_degenerate(&obs, 3);
    assert!(
        crlb_for_geometry(&sensors, &[1e-4; 3], v, 2.4, 2, false).is_none_or(|c| c.trace() > 1e6)
    );
}

#[test]
fn the_bound_grows_with_timing_noise_and_shrinks_with_more_rotations() {
    let sensors = layout(6, &[0.0; 8]);
    let v = Vector2::new(120.0, -80.0);
    let at = |sigma: f64, rot: u32| {
        crlb_for_geometry(&sensors, &[sigma; 6], v, 2.4, rot, false)
            .expect("regular")
            .trace()
            .sqrt()
    };
    let base = at(1e-4, 2);
    assert!(
        (at(1e-3, 2) / base - 10.0).abs() < 1e-6,
        "bound is linear in sigma"
    );
    assert!(at(1e-4, 4) < base);
}
