//! The engine-out flight (docs/MODEL.md §9) and the fit of (c1, c2) on
//! the reference January design: the flight is the nominal table to t_eo
//! and the §9-modified table after, one flight everywhere.
// Exact comparisons are deliberate: the commands before t_eo must be the
// nominal table's bit for bit (any blending with the modified table would
// show), and the two ways of flying the engine-out flight make the same
// arithmetic.
#![allow(clippy::float_cmp)]

use std::ops::ControlFlow;

use chango::engine::design::engine_out_fit::{
    fit_engine_out, fit_engine_out_until, FitError, FitOptions, FitSolver, FIT_STEPS,
};
use chango::engine::design::{design, DesignOptions, Targets};
use chango::engine::flight::adjust::apply_engine_out;
use chango::engine::flight::chi_table::ChiTable;
use chango::engine::flight::fly::{
    engine_out_checkpoint, fly_from_checkpoint, fly_table, fly_table_recorded, EngineOut,
    EngineOutTable,
};
use chango::engine::flight::sim::{Event, SeparationState, TableGuidance, Trajectory};
use chango::engine::models::case::EngineOutCase;
use chango::engine::models::model::Model;
use chango::engine::reference::MissionData;

fn january() -> (Model, ChiTable) {
    let case = MissionData::reference().case_for_month(1, None).unwrap();
    let model = Model::from_case(&case).unwrap();
    let r = design(&model, DesignOptions::default(), |_| {
        ControlFlow::Continue(())
    })
    .unwrap()
    .result;
    assert!(r.converged);
    (model, r.chi_table)
}

/// Coefficients large enough that the pitch modification is visible at
/// every modified row (1e-5 deg/ft is the heritage step).
const VISIBLE: EngineOutCase = EngineOutCase {
    c1_deg_per_ft: 2e-5,
    c2_deg_per_ft2: 3e-10,
};

fn modified_table(model: &Model, table: &ChiTable, dh_eo_ft: f64, c: &EngineOutCase) -> ChiTable {
    apply_engine_out(
        table,
        dh_eo_ft,
        model.core.count,
        model.core.max_throttle_pct,
        c,
    )
    .unwrap()
}

/// The engine-out flight at 40 s, checked at every step boundary: before
/// t_eo the commanded attitude and throttle are the nominal table's at the
/// flight's dh, from t_eo on the modified table's. Both comparisons are
/// exact (the simulation interpolates the same table at the same dh, so
/// any blending of the modified table into the commands before t_eo —
/// the departure docs/MODEL.md §14 lists — would show as a difference of the size of the
/// modification). The test is not vacuous: on the boundaries before t_eo
/// that lie above the last table row below dh_eo, the modified table's
/// commands differ from the nominal ones (the blending that must not be
/// flown), and one core engine is lost at t_eo.
#[test]
fn before_t_eo_the_nominal_table_after_it_the_modified_one() {
    let (model, table) = january();
    let t_eo = 40.0;
    let mut traj = Trajectory {
        every_step: true,
        samples: Vec::new(),
    };
    let (out, flown) = fly_table_recorded(
        &model,
        &table,
        Some(&EngineOut::modified(t_eo, VISIBLE)),
        &mut traj,
    )
    .unwrap();
    let flown = flown.unwrap();
    assert_eq!(flown.table, EngineOutTable::Modified);
    assert_eq!(flown.coefficients, Some(VISIBLE));
    let eo = out
        .events
        .iter()
        .find(|e| e.event == Event::EngineOut)
        .unwrap();
    assert!((eo.time_since_liftoff_s - t_eo).abs() < 1e-9);
    assert_eq!(flown.delta_altitude_ft, eo.delta_altitude_m / 0.3048);

    let nominal = table.guidance().unwrap();
    let modified_t = modified_table(&model, &table, flown.delta_altitude_ft, &VISIBLE);
    let modified = modified_t.guidance().unwrap();
    let dh_below_ft = table
        .rows
        .iter()
        .rev()
        .find(|r| r.delta_altitude_ft <= flown.delta_altitude_ft)
        .unwrap()
        .delta_altitude_ft;
    let (mut before, mut after, mut blended_before) = (0, 0, 0);
    for s in &traj.samples {
        let expected_from = if s.time_since_liftoff_s < eo.time_since_liftoff_s {
            before += 1;
            let m = modified.command(s.delta_altitude_m);
            let n = nominal.command(s.delta_altitude_m);
            if s.delta_altitude_m / 0.3048 > dh_below_ft && m != n {
                blended_before += 1;
            }
            &nominal
        } else {
            after += 1;
            &modified
        };
        let c = expected_from.command(s.delta_altitude_m);
        assert_eq!(
            (
                s.attitude.yaw_rad,
                s.attitude.pitch_rad,
                s.attitude.roll_rad,
                s.throttle_pct
            ),
            (
                c.attitude.yaw_rad,
                c.attitude.pitch_rad,
                c.attitude.roll_rad,
                c.throttle_pct
            ),
            "t = {} s, dh = {} m",
            s.time_since_liftoff_s,
            s.delta_altitude_m
        );
    }
    // 0.02-s steps: 2000 boundaries before 40 s, the rest after.
    assert!(before >= 2000 && after > 3000, "{before} / {after}");
    assert!(
        blended_before > 10,
        "the blending segment is flown before t_eo ({blended_before} boundaries)"
    );
    // One core engine fewer from t_eo on.
    let cp = out.engine_out_checkpoint.unwrap();
    assert_eq!(cp.engines(), model.core.count - 1);
}

fn max_separation_difference(a: &SeparationState, b: &SeparationState) -> f64 {
    [
        a.altitude_rate_m_s - b.altitude_rate_m_s,
        a.heading_deg - b.heading_deg,
        a.altitude_m - b.altitude_m,
        a.earth_relative_speed_m_s - b.earth_relative_speed_m_s,
        a.mass_kg - b.mass_kg,
        a.time_since_liftoff_s - b.time_since_liftoff_s,
    ]
    .iter()
    .fold(0.0f64, |m, d| m.max(d.abs()))
}

/// `fly --engine-out-s 60` (the engine-out flight with the mission's
/// coefficients, here (0, 0), and with visible ones) equals a second way of
/// computing it: fly the nominal table with the engine lost at 60 s, take
/// its state there, and continue from that state on the table modified
/// explicitly at that state's dh. Agreement to 1e-9 (m/s, deg, m, kg, s) —
/// the two make the same arithmetic, so this allows only for the
/// re-evaluation at the restart. And the flight differs from the
/// what-if with the table unmodified by metres per second at separation.
#[test]
fn fly_engine_out_equals_nominal_then_modified_from_the_state_at_t_eo() {
    let (model, table) = january();
    let t_eo = 60.0;
    for c in [model.case.mission.engine_out, VISIBLE] {
        let flight = fly_table(&model, &table, Some(&EngineOut::modified(t_eo, c))).unwrap();
        let cp = engine_out_checkpoint(&model, &table, t_eo).unwrap();
        assert!((cp.time_since_liftoff_s() - t_eo).abs() < 1e-9);
        assert_eq!(cp.engines(), model.core.count - 1);
        let dh_eo_ft = cp.delta_altitude_m() / 0.3048;
        assert_eq!(flight.engine_out.unwrap().delta_altitude_ft, dh_eo_ft);
        let modified = modified_table(&model, &table, dh_eo_ft, &c);
        let (second, events) =
            fly_from_checkpoint(&model, &modified.guidance().unwrap(), &cp).unwrap();
        let d = max_separation_difference(&flight.separation, &second);
        eprintln!("c = {c:?}: largest separation difference of the two ways {d:e}");
        assert!(d <= 1e-9, "{d}");
        assert_eq!(events, flight.events);

        let what_if = fly_table(
            &model,
            &table,
            Some(&EngineOut {
                table: EngineOutTable::Unmodified,
                ..EngineOut::modified(t_eo, c)
            }),
        )
        .unwrap();
        assert_eq!(
            what_if.engine_out.unwrap().table,
            EngineOutTable::Unmodified
        );
        assert_eq!(what_if.engine_out.unwrap().coefficients, None);
        let dhdot = flight.separation.altitude_rate_m_s - what_if.separation.altitude_rate_m_s;
        let dalt = flight.separation.altitude_m - what_if.separation.altitude_m;
        eprintln!(
            "c = {c:?}: modified - unmodified at separation: hdot {dhdot:+.4} m/s, altitude {dalt:+.1} m, heading {:+.5} deg",
            flight.separation.heading_deg - what_if.separation.heading_deg
        );
        assert!(dhdot.abs() > 1.0 && dalt.abs() > 100.0, "{dhdot} {dalt}");
    }
}

/// The fit (Levenberg–Marquardt) on three cases: it converges; each case's
/// reported cost is the §6 cost of the engine-out flight that `fly` makes
/// with the fitted coefficients (bit for bit: the fit continues each case
/// from its checkpoint, `fly` flies it whole); and the fit is a minimum —
/// the summed cost rises when either coefficient moves by a tenth of its
/// heritage step either way (a test independent of the solver's own
/// criteria), and it lies below the cost at (0, 0).
#[test]
fn the_fit_converges_to_a_minimum_of_the_engine_out_flights() {
    let (model, table) = january();
    let times = vec![30.0, 60.0, 90.0];
    let mut iterations = 0;
    let fit = fit_engine_out(
        &model,
        &table,
        &FitOptions {
            times_s: Some(times.clone()),
            threads: 2,
            ..FitOptions::default()
        },
        |p| {
            iterations = p.iteration;
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    eprintln!("{fit:#?}");
    assert_eq!(fit.solver, FitSolver::LevenbergMarquardt);
    assert!(fit.converged, "{}", fit.stop_reason);
    assert_eq!(fit.iterations, iterations);
    assert_eq!(fit.table_flown, "modified");
    let targets = Targets::of(&model);
    let summed = |c: EngineOutCase| -> f64 {
        times
            .iter()
            .map(|&t| {
                let f = fly_table(&model, &table, Some(&EngineOut::modified(t, c))).unwrap();
                targets.cost(&f.separation)
            })
            .sum()
    };
    for (case, &t) in fit.cases.iter().zip(&times) {
        let f = fly_table(
            &model,
            &table,
            Some(&EngineOut::modified(t, fit.coefficients())),
        )
        .unwrap();
        assert_eq!(case.t_eo_s, t);
        assert_eq!(case.cost, targets.cost(&f.separation));
        assert_eq!(case.dh_eo_ft, f.engine_out.unwrap().delta_altitude_ft);
    }
    let best = summed(fit.coefficients());
    assert_eq!(best, fit.summed_cost);
    assert!(best < summed(EngineOutCase::default()));
    for (k, step) in FIT_STEPS.iter().enumerate() {
        for sign in [-1.0, 1.0] {
            let mut c = fit.coefficients();
            if k == 0 {
                c.c1_deg_per_ft += sign * 0.1 * step;
            } else {
                c.c2_deg_per_ft2 += sign * 0.1 * step;
            }
            let j = summed(c);
            assert!(
                j > best,
                "moving coefficient {k} by {sign} x 0.1 step: {j} <= {best}"
            );
        }
    }
}

/// The stop closure ends a fit between two flights, not at the solver's
/// next iteration: raised after 12 flights (3 setup flights to t_eo, 3 at
/// the start, 6 of Powell's first line search), while the first iteration
/// needs more flights than that (counted on the same fit unstopped), the
/// fit ends with `Cancelled` and the observer never sees an iteration.
#[test]
fn a_raised_stop_ends_the_fit_before_its_next_flight() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let (model, table) = january();
    let options = FitOptions {
        solver: FitSolver::Powell,
        times_s: Some(vec![30.0, 60.0, 90.0]),
        threads: 1,
        ..FitOptions::default()
    };
    const ALLOWED: usize = 12;
    // Unstopped: the flights flown before the first iteration's report.
    let asked = AtomicUsize::new(0);
    let mut before_first = None;
    let go = fit_engine_out_until(
        &model,
        &table,
        &options,
        |_| {
            before_first = Some(asked.load(Ordering::SeqCst));
            ControlFlow::Break(())
        },
        &|| {
            asked.fetch_add(1, Ordering::SeqCst);
            false
        },
    );
    assert!(
        matches!(go, Err(FitError::Cancelled { iteration: 1 })),
        "{go:?}"
    );
    let before_first = before_first.expect("the first iteration is reported");
    assert!(before_first > ALLOWED, "{before_first} flights");

    // Stopped after ALLOWED flights: the first iteration is never reported.
    let asked = AtomicUsize::new(0);
    let mut seen = 0;
    let r = fit_engine_out_until(
        &model,
        &table,
        &options,
        |_| {
            seen += 1;
            ControlFlow::Continue(())
        },
        &|| asked.fetch_add(1, Ordering::SeqCst) >= ALLOWED,
    );
    assert!(matches!(r, Err(FitError::Cancelled { .. })), "{r:?}");
    assert_eq!(seen, 0, "the observer saw an iteration after the stop");
}
