//! Criterion benchmarks of the numerical core: one reference simulation at
//! the default 0.02 s step, one full reference design with each solver
//! (Powell from the initial guess; Newton from the initial guess with a
//! finite-difference Jacobian), and one Monte Carlo case (draw, warm-started
//! Newton design, flight on the second wind).
use std::hint::black_box;
use std::ops::ControlFlow;

use chango::engine::design::{design, DesignOptions, Solver, SolverKind};
use chango::engine::flight::sim::{simulate, Guidance, NoRecorder, RunOptions};
use chango::engine::models::model::Model;
use chango::engine::montecarlo::{MonteCarlo, SetSpec};
use chango::engine::reference::MissionData;
use criterion::{criterion_group, criterion_main, Criterion};

fn reference_model(month: u8) -> Model {
    let case = MissionData::reference()
        .case_for_month(month, None)
        .expect("reference case");
    Model::from_case(&case).expect("reference model")
}

fn bench_simulation(c: &mut Criterion) {
    let model = reference_model(1);
    let g = model.case.mission.initial_guess;
    c.bench_function("simulate_reference_jan_0.02s", |b| {
        b.iter(|| {
            simulate(
                black_box(&model),
                Guidance::Phases {
                    launch_azimuth_deg: g.launch_azimuth_deg,
                    pitch_rate_deg_s: g.pitch_rate_deg_s,
                },
                &RunOptions::default(),
                &mut NoRecorder,
            )
            .expect("reference run")
        })
    });
}

fn bench_design(c: &mut Criterion) {
    let model = reference_model(1);
    let mut group = c.benchmark_group("design");
    group.sample_size(10);
    group.bench_function("design_reference_jan", |b| {
        b.iter(|| {
            design(black_box(&model), DesignOptions::default(), |_| {
                ControlFlow::Continue(())
            })
            .expect("design")
        })
    });
    group.bench_function("design_reference_jan_newton", |b| {
        let options = DesignOptions {
            solver: Solver::Newton { start: None },
            ..DesignOptions::default()
        };
        b.iter(|| {
            design(black_box(&model), options, |_| ControlFlow::Continue(())).expect("design")
        })
    });
    group.finish();
}

fn bench_montecarlo(c: &mut Criterion) {
    let mut group = c.benchmark_group("montecarlo");
    group.sample_size(20);
    let mc = MonteCarlo::prepare(
        &MissionData::reference(),
        SetSpec::new(1000, 1, 1, SolverKind::Newton),
    )
    .expect("set");
    let mut i = 0u32;
    // Cycles through 1000 different cases, so the figure is a mean over
    // dispersions rather than one lucky case.
    group.bench_function("case_newton_jan", |b| {
        b.iter(|| {
            i = (i + 1) % 1000;
            black_box(mc.run_case(i))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_simulation, bench_design, bench_montecarlo);
criterion_main!(benches);
