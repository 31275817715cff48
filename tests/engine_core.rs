//! Integration tests of the numerical core on the shipped reference mission
//! (MODEL.md §1–5, §12): phases and events, attitude-law identities, case
//! errors naming their field, run failures naming their time and cause.

use chango::engine::error::{CaseError, FailureCause, SimError};
use chango::engine::flight::sim::{simulate, Event, Guidance, NoRecorder, RunOptions, Trajectory};
use chango::engine::geometry::frames::Euler321;
use chango::engine::models::case::Case;
use chango::engine::models::model::Model;
use chango::engine::reference::MissionData;

fn reference_case(month: u8) -> Case {
    MissionData::reference()
        .case_for_month(month, None)
        .expect("reference case")
}

fn nominal(case: &Case) -> Guidance<'static> {
    Guidance::Phases {
        launch_azimuth_deg: case.mission.initial_guess.launch_azimuth_deg,
        pitch_rate_deg_s: case.mission.initial_guess.pitch_rate_deg_s,
    }
}

fn run_recorded(
    case: &Case,
    every_step: bool,
) -> (chango::engine::flight::sim::RunOutput, Trajectory) {
    let model = Model::from_case(case).expect("valid case");
    let mut traj = Trajectory {
        every_step,
        samples: vec![],
    };
    let out =
        simulate(&model, nominal(case), &RunOptions::default(), &mut traj).expect("nominal run");
    (out, traj)
}

#[test]
fn every_phase_and_event_in_order_on_every_month() {
    for month in 1..=12 {
        let case = reference_case(month);
        let (out, _) = run_recorded(&case, false);
        let names: Vec<Event> = out.events.iter().map(|e| e.event).collect();
        assert_eq!(
            names,
            vec![
                Event::Liftoff,
                Event::PitchoverStart,
                Event::RampStart,
                Event::GravityTurnStart,
                Event::SrbSeparation
            ],
            "month {month}"
        );
        let t: Vec<f64> = out.events.iter().map(|e| e.time_s).collect();
        assert!(
            t.windows(2).all(|w| w[0] < w[1]),
            "strictly increasing times {t:?}"
        );
        // Ramp and gravity turn are time events since liftoff, on the grid.
        let lo = &out.events[0];
        assert!((out.events[2].time_since_liftoff_s - case.mission.ramp_start_s).abs() < 1e-9);
        assert!(
            (out.events[3].time_since_liftoff_s - case.mission.gravity_turn_start_s).abs() < 1e-9
        );
        // Tower clear is located at the tower height (to the 1e-9 s root).
        assert!((out.events[1].delta_altitude_m - case.mission.tower_clear_height_m).abs() < 1e-3);
        assert!(
            lo.time_s > 0.0 && lo.time_s < 1.0,
            "liftoff shortly after SRB ignition"
        );
    }
}

/// The reference separation state resembles Artemis I's (the project brief: "a little
/// over two minutes, about 43 km, about 1.8 km/s") at the January design
/// point; the bands are wide because the vehicle is representative.
#[test]
fn reference_separation_resembles_artemis_one() {
    let case = reference_case(1);
    let model = Model::from_case(&case).unwrap();
    let out = simulate(
        &model,
        Guidance::Phases {
            launch_azimuth_deg: 87.6,
            pitch_rate_deg_s: 0.47,
        },
        &RunOptions::default(),
        &mut NoRecorder,
    )
    .unwrap();
    let s = out.separation;
    assert!(
        (120.0..140.0).contains(&s.time_since_liftoff_s),
        "{}",
        s.time_since_liftoff_s
    );
    assert!(
        (38_000.0..50_000.0).contains(&s.altitude_m),
        "{}",
        s.altitude_m
    );
    assert!(
        (1_500.0..2_000.0).contains(&s.inertial_speed_m_s),
        "{}",
        s.inertial_speed_m_s
    );
    assert!((1.0e6..1.3e6).contains(&s.mass_kg), "{}", s.mass_kg);
}

/// With calm wind the gravity turn flies at zero angle of attack: body x is
/// put along the air-relative velocity at every evaluation, so alpha_t at the
/// step boundaries is zero to round-off (1e-6 deg allows for acos near 1).
#[test]
fn calm_gravity_turn_keeps_alpha_total_zero() {
    let mut case = reference_case(1);
    for v in case
        .environment
        .wind
        .north_m_s
        .iter_mut()
        .chain(case.environment.wind.east_m_s.iter_mut())
    {
        *v = 0.0;
    }
    let (out, traj) = run_recorded(&case, true);
    let t2 = out.event_time_s(Event::GravityTurnStart).unwrap();
    let after: Vec<_> = traj.samples.iter().filter(|s| s.time_s >= t2).collect();
    assert!(
        after.len() > 3000,
        "samples at every step of the gravity turn"
    );
    let worst = after
        .iter()
        .map(|s| s.alpha_total_rad.to_degrees())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-6,
        "alpha_t peak {worst} deg in a calm gravity turn"
    );
    // While before the ramp (pitchover) it is not zero: the test can fail.
    let t1 = out.event_time_s(Event::RampStart).unwrap();
    let before = traj
        .samples
        .iter()
        .filter(|s| s.time_s < t1 && s.time_since_liftoff_s > 10.0);
    assert!(
        before
            .map(|s| s.alpha_total_rad.to_degrees())
            .fold(0.0, f64::max)
            > 0.05
    );
}

/// At pitchover start the yaw command jumps from psi_0 to psi_L and roll
/// starts from phi_s = phi_0 + (psi_L - psi_0): with pitch 90 deg the body
/// axes do not move (MODEL.md §5.2). Also the roll program is continuous.
#[test]
fn roll_program_is_continuous_at_pitchover_start() {
    let case = reference_case(7);
    let (_, traj) = run_recorded(&case, true);
    let i = traj
        .samples
        .iter()
        .position(|s| s.event == Some(Event::PitchoverStart))
        .expect("pitchover row");
    let po = traj.samples[i];
    let rise = Euler321 {
        yaw_rad: case.mission.liftoff_yaw_deg.to_radians(),
        pitch_rad: std::f64::consts::FRAC_PI_2,
        roll_rad: case.mission.liftoff_roll_deg.to_radians(),
    };
    // The commanded angles change...
    assert!((po.attitude.yaw_rad - rise.yaw_rad).abs() > 0.1);
    assert!(
        (po.attitude.yaw_rad - case.mission.initial_guess.launch_azimuth_deg.to_radians()).abs()
            < 1e-12
    );
    // ...but the attitude matrix does not.
    let (a, b) = (rise.to_rotation(), po.attitude.to_rotation());
    for r in 0..3 {
        for c in 0..3 {
            assert!(
                (a.at(r, c) - b.at(r, c)).abs() < 1e-12,
                "C_BL[{r}][{c}] jumps"
            );
        }
    }
    // Roll after pitchover moves smoothly from phi_s (no jump at the next steps).
    let rolls: Vec<f64> = traj.samples[i..i + 50]
        .iter()
        .map(|s| s.attitude.roll_rad)
        .collect();
    assert!(rolls.windows(2).all(|w| (w[1] - w[0]).abs() < 0.01));
    assert!((rolls[0] - po.attitude.roll_rad).abs() < 1e-15);
}

/// The ramp starts from the pitchover attitude: alpha and beta at t_1 under
/// the ramp law equal those under the pitchover law (continuity, MODEL.md 5.3).
#[test]
fn attitude_is_continuous_at_ramp_start() {
    let case = reference_case(1);
    let (_, traj) = run_recorded(&case, true);
    let i = traj
        .samples
        .iter()
        .position(|s| s.event == Some(Event::RampStart))
        .unwrap();
    let before = traj.samples[i - 1];
    let at = traj.samples[i];
    // One step (0.02 s) earlier the pitchover attitude differs by at most a step of pitch.
    let dpitch = (at.attitude.pitch_rad - before.attitude.pitch_rad)
        .abs()
        .to_degrees();
    assert!(dpitch < 0.02, "pitch jumps {dpitch} deg at ramp start");
    let pitchover_pitch = std::f64::consts::FRAC_PI_2
        - case.mission.initial_guess.pitch_rate_deg_s.to_radians()
            * (at.time_s
                - traj
                    .samples
                    .iter()
                    .find(|s| s.event == Some(Event::PitchoverStart))
                    .unwrap()
                    .time_s);
    assert!((at.attitude.pitch_rad - pitchover_pitch).abs() < 1e-9);
}

fn expect_case_error(case: &Case, field_fragment: &str, rule_fragment: &str) {
    match Model::from_case(case) {
        Err(CaseError::Invalid { field, rule }) => {
            assert!(
                field.contains(field_fragment),
                "field `{field}` should name `{field_fragment}`"
            );
            assert!(
                rule.contains(rule_fragment),
                "rule `{rule}` should say `{rule_fragment}`"
            );
        }
        other => panic!("expected an invalid-field error for {field_fragment}, got {other:?}"),
    }
}

#[test]
fn nan_in_a_table_is_refused_naming_it() {
    let mut c = reference_case(1);
    c.vehicle.srb.thrust_vac_n.value[5] = f64::NAN;
    expect_case_error(&c, "vehicle.srb.thrust_vac_n", "value[5]");
    let mut c = reference_case(1);
    c.environment.atmosphere.temperature_k[3] = f64::NAN;
    expect_case_error(&c, "environment.atmosphere", "temperature_k[3]");
}

#[test]
fn unsorted_axis_is_refused() {
    let mut c = reference_case(1);
    c.vehicle.aero.axial_force_coefficient.mach.swap(2, 3);
    expect_case_error(
        &c,
        "vehicle.aero.axial_force_coefficient",
        "strictly increasing",
    );
}

#[test]
fn mismatched_lengths_are_refused() {
    let mut c = reference_case(1);
    c.mission.throttle_pct.value.pop();
    expect_case_error(&c, "mission.throttle_pct", "values but the axis");
}

#[test]
fn gravity_turn_before_ramp_is_refused() {
    let mut c = reference_case(1);
    c.mission.gravity_turn_start_s = c.mission.ramp_start_s;
    expect_case_error(
        &c,
        "mission.gravity_turn_start_s",
        "must exceed ramp_start_s",
    );
}

#[test]
fn zero_target_is_refused() {
    let mut c = reference_case(1);
    c.mission.targets.heading_deg = 0.0;
    expect_case_error(&c, "mission.targets.heading_deg", "non-zero");
}

#[test]
fn separation_thrust_never_reached_is_refused() {
    let mut c = reference_case(1);
    c.vehicle.srb.separation_thrust_n = -1.0;
    expect_case_error(&c, "vehicle.srb.separation_thrust_n", "> 0");
    let mut c = reference_case(1);
    // Tail-off that stops at 2 MN: the booster never falls to 1 MN.
    let last = c.vehicle.srb.thrust_vac_n.value.len() - 1;
    for v in &mut c.vehicle.srb.thrust_vac_n.value[last - 3..] {
        *v = 2.0e6;
    }
    expect_case_error(&c, "vehicle.srb.separation_thrust_n", "never falls");
}

#[test]
fn integration_step_must_divide_a_second() {
    let mut c = reference_case(1);
    c.mission.integration_step_s = 0.03;
    expect_case_error(&c, "mission.integration_step_s", "whole number");
}

#[test]
fn missing_required_field_is_named() {
    let case = reference_case(1);
    let mut v: serde_json::Value = serde_json::from_str(&case.to_json_pretty()).unwrap();
    v["mission"].as_object_mut().unwrap().remove("ramp_start_s");
    match Case::from_json(&v.to_string()) {
        Err(CaseError::Parse { path, message }) => {
            assert!(message.contains("ramp_start_s"), "{message}");
            assert_eq!(path, "mission");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn misspelt_optional_field_is_refused_not_defaulted() {
    let case = reference_case(1);
    let mut v: serde_json::Value = serde_json::from_str(&case.to_json_pretty()).unwrap();
    v["mission"]["integration_step"] = serde_json::json!(0.01);
    let e = Case::from_json(&v.to_string()).unwrap_err();
    assert!(e.to_string().contains("integration_step"), "{e}");
    // provenance is free-form
    v["mission"]
        .as_object_mut()
        .unwrap()
        .remove("integration_step");
    v["environment"]["provenance"] = serde_json::json!({"balloon": "B-17", "anything": [1, 2]});
    assert!(Case::from_json(&v.to_string()).is_ok());
}

#[test]
fn case_json_round_trips() {
    let case = reference_case(4);
    let back = Case::from_json(&case.to_json_pretty()).unwrap();
    assert_eq!(back, case);
}

/// A case whose atmosphere stops below the flight is a run failure with its
/// time and cause (not a case error: it depends on the trajectory).
#[test]
fn atmosphere_below_the_flight_is_a_run_failure_with_time() {
    let mut c = reference_case(1);
    let a = &mut c.environment.atmosphere;
    let keep = a.altitude_m.iter().position(|&h| h > 20_000.0).unwrap();
    a.altitude_m.truncate(keep);
    a.pressure_pa.truncate(keep);
    a.density_kg_m3.truncate(keep);
    a.temperature_k.truncate(keep);
    let model = Model::from_case(&c).expect("valid case: the table covers the pad");
    match simulate(&model, nominal(&c), &RunOptions::default(), &mut NoRecorder) {
        Err(SimError::Run(f)) => {
            assert!(
                matches!(f.cause, FailureCause::LeftAtmosphere { .. }),
                "{f}"
            );
            assert!(
                f.time_s > 40.0 && f.time_s < 100.0,
                "fails on the way up, at {}",
                f.time_s
            );
            assert!(f.to_string().contains("atmosphere table"), "{f}");
        }
        other => panic!("expected a run failure, got {other:?}"),
    }
}

/// A ramp start before tower clear is a run failure, not a case error.
#[test]
fn ramp_before_pitchover_is_a_run_failure() {
    let mut c = reference_case(1);
    c.mission.ramp_start_s = 3.0;
    c.mission.gravity_turn_start_s = 10.0;
    let model = Model::from_case(&c).unwrap();
    let e = simulate(&model, nominal(&c), &RunOptions::default(), &mut NoRecorder).unwrap_err();
    assert!(
        matches!(e, SimError::Run(f) if matches!(f.cause, FailureCause::RampBeforePitchover { .. }))
    );
}

/// The PMBT moves separation: a warm motor burns faster (MODEL.md §4).
#[test]
fn warm_pmbt_separates_earlier() {
    let md = MissionData::reference();
    let cold = Model::from_case(&md.case_for_month(1, Some(40.0)).unwrap()).unwrap();
    let warm = Model::from_case(&md.case_for_month(1, Some(90.0)).unwrap()).unwrap();
    assert!(warm.separation_time_s < cold.separation_time_s - 3.0);
    // Independent value: F(t) = k F_ref(k t) falls to F_sep where
    // F_ref(tau) = F_sep / k on the reference table's last falling segment,
    // t = tau / k; k = exp(s (T - T_ref)).
    let srb = &md.vehicle.srb;
    for (model, pmbt) in [(&cold, 40.0), (&warm, 90.0)] {
        let k = (srb.burn_rate_sensitivity_per_f * (pmbt - srb.reference_pmbt_f)).exp();
        let thr = srb.separation_thrust_n / k;
        let (t, f) = (&srb.thrust_vac_n.time_s, &srb.thrust_vac_n.value);
        let i = (1..t.len())
            .find(|&i| f[i] <= thr && f[i - 1] > thr && t[i] > 10.0)
            .unwrap();
        let tau = t[i - 1] + (f[i - 1] - thr) / (f[i - 1] - f[i]) * (t[i] - t[i - 1]);
        assert!((model.separation_time_s - tau / k).abs() < 1e-9);
    }
}
