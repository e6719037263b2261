//! The coverage map's speed: 1000 x 1000 cells with 8 sensors, on one thread and
//! on two (docs/performance.md, docs/planning.md).
//!
//!   cargo bench --bench coverage

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;

use beamfix::plan::grid::{coverage_map, ActiveSet, Assumptions, Grid};

fn octagon() -> ActiveSet {
    let positions_m: Vec<Vector2<f64>> = (0..8)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / 8.0 + std::f64::consts::FRAC_PI_8;
            Vector2::new(2000.0 * a.cos(), 2000.0 * a.sin())
        })
        .collect();
    ActiveSet {
        sigma_s: vec![1e-4; positions_m.len()],
        positions_m,
    }
}

fn bench(c: &mut Criterion) {
    let set = octagon();
    let a = Assumptions {
        period_s: 2.4,
        rotations: 2,
        period_known: false,
        singular_hdop: 100.0,
    };
    let grid = Grid::around(&set.positions_m, 250.0, 1000).expect("grid");
    assert_eq!((grid.nx, grid.ny), (1000, 1000));
    let mut g = c.benchmark_group("coverage_1000x1000_8_sensors");
    g.sample_size(10);
    for threads in [1, 2] {
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| coverage_map(grid, &set, &a, None, threads).expect("map"));
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
