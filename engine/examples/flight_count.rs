//! A measurement harness for instruction counts (`valgrind --tool=callgrind`):
//! flies the reference January flight at the initial guess, or designs it,
//! and prints what it did. `cargo run --release -p chango-engine --example
//! flight_count -- [flight|powell|newton] [repeats] [month] [sounding]`.
use std::ops::ControlFlow;

use chango_engine::design::{design, DesignOptions, Solver};
use chango_engine::flight::sim::{simulate, Guidance, NoRecorder, RunOptions};
use chango_engine::models::model::Model;
use chango_engine::reference::MissionData;

fn main() {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or_else(|| "flight".into());
    let repeats: u32 = args.next().map_or(1, |s| s.parse().expect("repeats"));
    let month: u8 = args.next().map_or(1, |s| s.parse().expect("month"));
    // An optional fourth argument: a sounding file flown on the reference
    // mission (as `chango design --sounding FILE --month M`).
    let case = match args.next() {
        Some(path) => {
            let text = std::fs::read_to_string(&path).expect("sounding file");
            let measured =
                chango_engine::environment::parse_profile_text(&text, None).expect("sounding");
            MissionData::reference()
                .case_for_profile(month, &measured, None, None)
                .expect("sounding case")
        }
        None => MissionData::reference()
            .case_for_month(month, None)
            .expect("reference case"),
    };
    let model = Model::from_case(&case).expect("reference model");
    let g = case.mission.initial_guess;
    for _ in 0..repeats {
        match what.as_str() {
            "flight" => {
                let out = simulate(
                    &model,
                    Guidance::Phases {
                        launch_azimuth_deg: g.launch_azimuth_deg,
                        pitch_rate_deg_s: g.pitch_rate_deg_s,
                    },
                    &RunOptions::default(),
                    &mut NoRecorder,
                )
                .expect("reference run");
                println!(
                    "evaluations {} hdot {:?} heading {:?}",
                    out.derivative_evaluations,
                    out.separation.altitude_rate_m_s,
                    out.separation.heading_deg
                );
            }
            "powell" | "newton" => {
                let options = DesignOptions {
                    solver: if what == "newton" {
                        Solver::Newton { start: None }
                    } else {
                        Solver::Powell
                    },
                    ..DesignOptions::default()
                };
                let r = design(&model, options, |_| ControlFlow::Continue(()))
                    .expect("design")
                    .result;
                println!(
                    "evaluations {} cost {:?} sha {}",
                    r.cost_evaluations, r.cost, r.chi_table_sha256
                );
            }
            other => panic!("unknown {other}"),
        }
    }
}
