//! Monte Carlo sets (docs/MODEL.md §13.2): reproducibility, switched-off dispersions,
//! the dispersed profiles' statistics against the RRA tables, and the
//! Newton solver against Powell.

// "Exactly nominal" and "the same case" are bit-for-bit properties: these
// tests compare floats exactly on purpose.
#![allow(clippy::float_cmp)]

use std::ops::ControlFlow;
use std::sync::atomic::AtomicBool;

use chango::engine::data::rra;
use chango::engine::design::{design, DesignOptions, NewtonStart, Solver, SolverKind};
use chango::engine::flight::chi_table::ChiTableRecorder;
use chango::engine::flight::sim::{simulate, Guidance, RunOptions};
use chango::engine::models::case::Case;
use chango::engine::models::model::Model;
use chango::engine::montecarlo::{run_cases, Dispersions, MonteCarlo, SetSpec, Summary};
use chango::engine::reference::MissionData;

fn prepare(spec: SetSpec) -> MonteCarlo {
    MonteCarlo::prepare(&MissionData::reference(), spec).expect("set prepares")
}

/// The parts of a case a dispersion may change (everything but provenance).
fn without_provenance(c: &Case) -> Case {
    let mut c = c.clone();
    c.environment.provenance = None;
    c
}

#[test]
fn same_seed_and_index_give_the_same_case_on_one_and_two_threads() {
    let mc = prepare(SetSpec::new(6, 20261212, 1, SolverKind::Newton));
    let cancel = AtomicBool::new(false);
    let one = run_cases(&mc, 0..6, 1, &cancel, |_| {});
    let two = run_cases(&mc, 0..6, 2, &cancel, |_| {});
    assert_eq!(one.len(), 6);
    assert_eq!(one, two, "outcomes differ between 1 and 2 threads");
    // Any case re-run alone, out of order, by its index.
    assert_eq!(mc.run_case(4), one[4]);
    // And a set prepared afresh (another process or replica) agrees.
    let again = prepare(SetSpec::new(6, 20261212, 1, SolverKind::Newton));
    assert_eq!(again.run_case(2), one[2]);
    // Different indices and seeds are different cases.
    assert_ne!(one[0].draw, one[1].draw);
    let other = prepare(SetSpec::new(6, 20261213, 1, SolverKind::Newton));
    assert_ne!(other.cases_of(0).2, mc.cases_of(0).2);
    for o in &one {
        let d = o.design.as_ref().expect("designed");
        assert!(
            d.converged,
            "case {} did not converge: {:?}",
            o.index, d.reason
        );
        assert!(
            o.flight.is_some(),
            "case {} not flown: {:?}",
            o.index,
            o.error
        );
    }
}

#[test]
fn switched_off_dispersions_are_exactly_nominal() {
    let mut spec = SetSpec::new(10, 7, 3, SolverKind::Newton);
    spec.dispersions = Dispersions::none();
    let mc = prepare(spec.clone());
    let nominal = without_provenance(mc.nominal_case());
    for i in [0, 1, 9] {
        let (d, f, draw) = mc.cases_of(i);
        assert_eq!(without_provenance(&d), nominal, "design case {i}");
        assert_eq!(without_provenance(&f), nominal, "flight case {i}");
        assert_eq!(draw.pmbt_f, nominal.environment.pmbt_f);
        assert_eq!(draw.wind_change_rms_m_s, 0.0);
    }
    // All on, then each off in turn: the switched-off part is nominal and
    // every other part is drawn exactly as with all on (its own stream).
    let all_on = prepare(SetSpec::new(10, 7, 3, SolverKind::Newton));
    let (on, on_flight, on_draw) = all_on.cases_of(5);
    type SwitchOff = fn(&mut Dispersions);
    let variants: [(&str, SwitchOff); 6] = [
        ("wind", |d| d.wind.enabled = false),
        ("atmosphere", |d| d.atmosphere.enabled = false),
        ("pmbt", |d| d.pmbt.enabled = false),
        ("srb", |d| d.srb.enabled = false),
        ("core", |d| d.core.enabled = false),
        ("liftoff_mass", |d| d.liftoff_mass.enabled = false),
    ];
    for (name, off) in variants {
        let mut s = SetSpec::new(10, 7, 3, SolverKind::Newton);
        off(&mut s.dispersions);
        let (c, _, draw) = prepare(s).cases_of(5);
        let (v, e) = (&c.vehicle, &c.environment);
        let (nv, ne) = (&nominal.vehicle, &nominal.environment);
        let (ov, oe) = (&on.vehicle, &on.environment);
        match name {
            "wind" => {
                assert_eq!(e.wind, ne.wind);
                assert_eq!(e.atmosphere, oe.atmosphere);
            }
            "atmosphere" => {
                assert_eq!(e.atmosphere, ne.atmosphere);
                assert_eq!(e.wind, oe.wind);
            }
            "pmbt" => {
                assert_eq!(e.pmbt_f, ne.pmbt_f);
                assert_eq!(v.srb, ov.srb);
            }
            "srb" => {
                assert_eq!(v.srb, nv.srb);
                assert_eq!(e.pmbt_f, oe.pmbt_f);
            }
            "core" => {
                assert_eq!(v.core, nv.core);
                assert_eq!(v.ignition_mass_kg, ov.ignition_mass_kg);
            }
            _ => {
                assert_eq!(v.ignition_mass_kg, nv.ignition_mass_kg);
                assert_eq!(v.core, ov.core);
            }
        }
        // The switched-off part differs from the all-on draw (so the
        // comparison above could fail), and the draw record says nominal.
        assert_ne!(without_provenance(&c), without_provenance(&on), "{name}");
        if name == "pmbt" {
            assert_ne!(on_draw.pmbt_f, draw.pmbt_f);
        }
    }
    // Only the wind differs between the design and flight cases.
    let mut a = without_provenance(&on);
    let b = without_provenance(&on_flight);
    assert_ne!(a.environment.wind, b.environment.wind);
    a.environment.wind = b.environment.wind.clone();
    assert_eq!(a, b);
}

/// Sample mean, standard deviation and correlation.
fn stats(x: &[f64], y: &[f64]) -> (f64, f64, f64, f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sx = (x.iter().map(|a| (a - mx).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let sy = (y.iter().map(|a| (a - my).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let r = x
        .iter()
        .zip(y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / ((n - 1.0) * sx * sy);
    (mx, sx, my, sy, r)
}

/// Over N = 3000 draws, the dispersed winds at RRA table heights have the
/// table's mean, standard deviations and U–V correlation, and so does the
/// second (later) wind. Tolerances are 5 standard errors of each estimate:
/// mean 5 sd / sqrt(N); sd 5 sd / sqrt(2N) (normal data); correlation
/// 5 (1 - r^2) / sqrt(N). The vertical correlation of U between 10 and
/// 11 km is the Matérn-3/2 value at 1 km, and the r.m.s. change to the
/// second wind is sd sqrt(2 (1 - rho_t)).
#[test]
fn dispersed_winds_have_the_rra_statistics() {
    const N: u32 = 3000;
    let month = 7;
    let mc = prepare(SetSpec::new(N, 99, month, SolverKind::Newton));
    let n_g = mc.nominal_case().mission.geoid_undulation_m;
    let axis = mc.nominal_case().environment.wind.altitude_m.clone();
    let rows = rra::cape_canaveral_winds_2006()
        .unwrap()
        .month(month)
        .unwrap()
        .rows();
    let node = |z: f64| {
        axis.iter()
            .position(|h| (h - (z + n_g)).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no node at Z = {z}"))
    };
    let heights = [2_000.0, 10_000.0, 11_000.0, 14_000.0, 30_000.0];
    let idx: Vec<usize> = heights.iter().map(|&z| node(z)).collect();
    let mut east = vec![Vec::new(); heights.len()];
    let mut north = vec![Vec::new(); heights.len()];
    let mut east2 = vec![Vec::new(); heights.len()];
    let mut north2 = vec![Vec::new(); heights.len()];
    for i in 0..N {
        let (d, f, _) = mc.cases_of(i);
        for (k, &j) in idx.iter().enumerate() {
            east[k].push(d.environment.wind.east_m_s[j]);
            north[k].push(d.environment.wind.north_m_s[j]);
            east2[k].push(f.environment.wind.east_m_s[j]);
            north2[k].push(f.environment.wind.north_m_s[j]);
        }
    }
    let n = f64::from(N);
    for (k, &z) in heights.iter().enumerate() {
        let row = rows.iter().find(|r| r.altitude_msl_m == z).unwrap();
        for (e, no, which) in [
            (&east[k], &north[k], "design"),
            (&east2[k], &north2[k], "later"),
        ] {
            let (mu, su, mv, sv, r) = stats(e, no);
            let ctx = format!("{which} wind at Z = {z} m");
            assert!(
                (mu - row.mean_u_m_s).abs() < 5.0 * row.sd_u_m_s / n.sqrt(),
                "{ctx}: mean U {mu} vs {}",
                row.mean_u_m_s
            );
            assert!(
                (mv - row.mean_v_m_s).abs() < 5.0 * row.sd_v_m_s / n.sqrt(),
                "{ctx}: mean V {mv} vs {}",
                row.mean_v_m_s
            );
            assert!(
                (su - row.sd_u_m_s).abs() < 5.0 * row.sd_u_m_s / (2.0 * n).sqrt(),
                "{ctx}: sd U {su} vs {}",
                row.sd_u_m_s
            );
            assert!(
                (sv - row.sd_v_m_s).abs() < 5.0 * row.sd_v_m_s / (2.0 * n).sqrt(),
                "{ctx}: sd V {sv} vs {}",
                row.sd_v_m_s
            );
            // (+1e-3: the first-order standard error vanishes as |r| -> 1.)
            assert!(
                (r - row.r_uv).abs() < 5.0 * (1.0 - row.r_uv * row.r_uv) / n.sqrt() + 1e-3,
                "{ctx}: r {r} vs {}",
                row.r_uv
            );
        }
    }
    // Vertical correlation of U between 10 and 11 km (Matérn-3/2, L = 5 km).
    let l = 5_000.0;
    let d = 3f64.sqrt() * 1_000.0 / l;
    let expected = (1.0 + d) * (-d).exp();
    let (_, _, _, _, r) = stats(&east[1], &east[2]);
    assert!(
        (r - expected).abs() < 5.0 * (1.0 - expected * expected) / n.sqrt(),
        "rho(1 km) {r} vs {expected}"
    );
    // R.m.s. change of U at 14 km over the default 3 h.
    let rho_t = (-3.0f64 / 60.0).exp();
    let row = rows.iter().find(|r| r.altitude_msl_m == 14_000.0).unwrap();
    let change: Vec<f64> = east[3].iter().zip(&east2[3]).map(|(a, b)| b - a).collect();
    let rms = (change.iter().map(|c| c * c).sum::<f64>() / n).sqrt();
    let want = row.sd_u_m_s * (2.0 * (1.0 - rho_t)).sqrt();
    assert!(
        (rms - want).abs() < 5.0 * want / (2.0 * n).sqrt(),
        "change rms {rms} vs {want}"
    );
}

/// Dispersed temperature and density at Table II heights have the table's
/// mean (the nominal profile is the table's mean temperature; density is
/// the gas-law density of the mean p and T, within 1 % of the table's)
/// and relative standard deviations, within 5 standard errors; the gas
/// law then reproduces the table's pressure spread to 15 % (first order in
/// the deviations, and the T–rho correlation is limited to [-1, 1]).
#[test]
fn dispersed_atmosphere_has_the_rra_statistics() {
    const N: u32 = 3000;
    let month = 1;
    let mc = prepare(SetSpec::new(N, 5, month, SolverKind::Newton));
    let nominal = mc.nominal_case().environment.atmosphere.clone();
    let n_g = mc.nominal_case().mission.geoid_undulation_m;
    let rows = rra::cape_canaveral_thermo_2019()
        .unwrap()
        .month(month)
        .unwrap()
        .rows();
    let n = f64::from(N);
    for z in [1_000.0, 12_000.0, 25_000.0] {
        let j = nominal
            .altitude_m
            .iter()
            .position(|h| (h - (z + n_g)).abs() < 1e-6)
            .unwrap();
        let row = rows.iter().find(|r| r.altitude_msl_m == z).unwrap();
        let mut t = Vec::new();
        let mut rho = Vec::new();
        let mut p = Vec::new();
        for i in 0..N {
            let a = mc.cases_of(i).0.environment.atmosphere;
            t.push(a.temperature_k[j]);
            rho.push(a.density_kg_m3[j]);
            p.push(a.pressure_pa[j]);
        }
        let (mt, st, mr, sr, _) = stats(&t, &rho);
        let (mp, sp, _, _, _) = stats(&p, &p);
        let ctx = format!("Z = {z} m");
        assert!(
            (mt - row.mean_temperature_k).abs() < 5.0 * row.sd_temperature_k / n.sqrt(),
            "{ctx}: mean T {mt}"
        );
        assert!(
            (st - row.sd_temperature_k).abs() < 5.0 * row.sd_temperature_k / (2.0 * n).sqrt(),
            "{ctx}: sd T {st} vs {}",
            row.sd_temperature_k
        );
        assert!(
            (mr / nominal.density_kg_m3[j] - 1.0).abs() < 5.0 * sr / mr / n.sqrt(),
            "{ctx}: mean rho {mr}"
        );
        assert!(
            (mr / row.mean_density_kg_m3 - 1.0).abs() < 0.01,
            "{ctx}: rho {mr} vs table {}",
            row.mean_density_kg_m3
        );
        let rel_sd = row.sd_density_kg_m3 / row.mean_density_kg_m3;
        // (+1e-4: the sample ratio sd/mean also carries the sample mean's
        // error, about rel_sd / sqrt(N) relative.)
        assert!(
            (sr / mr - rel_sd).abs() < 5.0 * rel_sd / (2.0 * n).sqrt() + 1e-4,
            "{ctx}: rel sd rho {} vs {rel_sd}",
            sr / mr
        );
        let rel_p = row.sd_pressure_pa / row.mean_pressure_pa;
        assert!(
            ((sp / mp) / rel_p - 1.0).abs() < 0.15,
            "{ctx}: rel sd p {} vs table {rel_p}",
            sp / mp
        );
    }
}

/// PMBT stays inside the truncation range however wide the spread, and
/// a wide spread about a mean near the top is pulled down by the cut.
#[test]
fn pmbt_is_truncated_to_the_qualification_range() {
    let mut spec = SetSpec::new(2000, 3, 7, SolverKind::Newton);
    spec.dispersions.pmbt.sd_f = 30.0;
    let mc = prepare(spec);
    let nominal = mc.nominal_case().environment.pmbt_f;
    let draws: Vec<f64> = (0..2000).map(|i| mc.cases_of(i).2.pmbt_f).collect();
    assert!(draws.iter().all(|p| (40.0..=90.0).contains(p)));
    assert!(draws.iter().any(|p| *p > 88.0) && draws.iter().any(|p| *p < 42.0));
    let mean = draws.iter().sum::<f64>() / 2000.0;
    // July's nominal is 81 F: the upper cut is nearer, so the mean falls.
    // The truncated normal's mean is mu + sd (phi(a) - phi(b)) / (Phi(b) -
    // Phi(a)) with a = -41/30, b = 9/30: 81 - 12.7 = 68.3 F, its sample
    // standard error about 0.3 F; 3 F below nominal is a safe bound.
    assert!(mean < nominal - 3.0, "mean {mean} vs nominal {nominal}");
}

/// Newton (from the case's initial guess, and warm-started from another
/// month's solution) reaches Powell's solution within 1e-4 deg and 1e-5
/// deg/s in every month of the reference mission.
#[test]
fn newton_reaches_the_powell_solution() {
    let mission = MissionData::reference();
    let jan = Model::from_case(&mission.case_for_month(1, None).unwrap()).unwrap();
    let cont = |_: &_| ControlFlow::Continue(());
    let jan_powell = design(&jan, DesignOptions::default(), cont).unwrap().result;
    let warm = NewtonStart::at(&jan, jan_powell.solution).unwrap();
    for month in 1..=12 {
        let model = Model::from_case(&mission.case_for_month(month, None).unwrap()).unwrap();
        let powell = design(&model, DesignOptions::default(), cont)
            .unwrap()
            .result;
        for start in [None, Some(warm)] {
            let options = DesignOptions {
                solver: Solver::Newton { start },
                ..DesignOptions::default()
            };
            let newton = design(&model, options, cont).unwrap().result;
            let ctx = format!("month {month}, warm start {}", start.is_some());
            assert!(newton.converged, "{ctx}: {:?}", newton.reason);
            assert_eq!(newton.solver, SolverKind::Newton);
            let daz = newton.solution.launch_azimuth_deg - powell.solution.launch_azimuth_deg;
            let dpr = newton.solution.pitch_rate_deg_s - powell.solution.pitch_rate_deg_s;
            assert!(daz.abs() < 1e-4, "{ctx}: azimuth differs by {daz}");
            assert!(dpr.abs() < 1e-5, "{ctx}: pitch rate differs by {dpr}");
            // Converged means |e|^2 <= 1e-14: |heading error| <= 91 * 1e-7
            // = 9e-6 deg and |hdot error| <= 700 * 1e-7 = 7e-5 m/s; the
            // bounds below are an order of magnitude looser.
            assert!(newton.separation_errors.heading_deg.abs() < 1e-4, "{ctx}");
            assert!(
                newton.separation_errors.altitude_rate_m_s.abs() < 1e-3,
                "{ctx}"
            );
            assert!(newton.cost_evaluations < powell.cost_evaluations, "{ctx}");
            // Newton reuses its last evaluation's recording: the table is
            // the one a fresh run at its solution records.
            let mut recorder = ChiTableRecorder::default();
            simulate(
                &model,
                Guidance::Phases {
                    launch_azimuth_deg: newton.solution.launch_azimuth_deg,
                    pitch_rate_deg_s: newton.solution.pitch_rate_deg_s,
                },
                &RunOptions::default(),
                &mut recorder,
            )
            .unwrap();
            assert_eq!(
                recorder.finish().csv_sha256(),
                newton.chi_table_sha256,
                "{ctx}"
            );
        }
    }
}

/// The summary's counts agree with the outcomes: the histogram covers
/// every design, converged counts add up, percentiles are ordered.
#[test]
fn summary_accounts_for_every_case() {
    let spec = SetSpec::new(8, 11, 9, SolverKind::Newton);
    let mc = prepare(spec.clone());
    let outcomes = run_cases(&mc, 0..8, 2, &AtomicBool::new(false), |_| {});
    let s = Summary::of(&spec, mc.nominal_solution(), &outcomes);
    assert_eq!(s.recorded, 8);
    let hist_total: u32 = s.iteration_histogram.iter().map(|b| b.count).sum();
    assert_eq!(hist_total, s.designed);
    let hist_conv: u32 = s.iteration_histogram.iter().map(|b| b.converged).sum();
    assert_eq!(hist_conv, s.converged);
    assert_eq!(
        s.failures.len() as u32,
        8 - outcomes
            .iter()
            .filter(|o| o.converged()
                && o.flight.is_some()
                && !o.design.as_ref().is_some_and(|d| d.on_bound))
            .count() as u32
    );
    let a = s.flight_alpha_total_peak_deg.unwrap();
    assert!(a.min <= a.p50 && a.p50 <= a.p90 && a.p90 <= a.p99 && a.p99 <= a.max);
    let g = s.flight_gravity_turn_alpha_total_peak_deg.unwrap();
    assert!(g.max <= a.max, "a phase's peak cannot exceed the flight's");
    // Reordering the outcomes does not change the summary.
    let mut rev = outcomes.clone();
    rev.reverse();
    assert_eq!(Summary::of(&spec, mc.nominal_solution(), &rev), s);
}

#[test]
fn bad_specs_name_the_field() {
    let mission = MissionData::reference();
    let check = |spec: SetSpec, field: &str| {
        let err = MonteCarlo::prepare(&mission, spec).unwrap_err().to_string();
        assert!(err.starts_with(field), "{err:?} should name {field}");
    };
    check(SetSpec::new(0, 1, 1, SolverKind::Powell), "cases");
    check(SetSpec::new(10, 1, 13, SolverKind::Powell), "month");
    let mut s = SetSpec::new(10, 1, 1, SolverKind::Powell);
    s.dispersions.srb.thrust_sd_fraction = -0.01;
    check(s, "dispersions.srb.thrust_sd_fraction");
    let mut s = SetSpec::new(10, 1, 1, SolverKind::Powell);
    s.dispersions.wind.correlation_length_m = f64::NAN;
    check(s, "dispersions.wind.correlation_length_m");
    let mut s = SetSpec::new(10, 1, 1, SolverKind::Powell);
    s.dispersions.pmbt.min_f = 95.0;
    check(s, "dispersions.pmbt.max_f");
    let bad = r#"{"cases": 5, "seed": 1, "month": 1, "dispersions": {"wind": {"enabeld": false}}}"#;
    let err = chango::engine::models::case::parse_json::<SetSpec>(bad).unwrap_err();
    assert!(err.field().starts_with("dispersions.wind"), "{err}");
    assert!(err.to_string().contains("enabeld"), "{err}");
}

/// A start outside the bounds is refused by both solvers with the same
/// reason, naming the bounds (no run is made there).
#[test]
fn an_infeasible_start_is_refused_by_both_solvers() {
    use chango::engine::design::DesignError;
    let mut case = MissionData::reference().case_for_month(1, None).unwrap();
    case.mission.initial_guess.launch_azimuth_deg = 130.0;
    let model = Model::from_case(&case).unwrap();
    for solver in [Solver::Powell, Solver::Newton { start: None }] {
        let options = DesignOptions {
            solver,
            ..DesignOptions::default()
        };
        match design(&model, options, |_| ControlFlow::Continue(())) {
            Err(DesignError::NoFeasibleRun(why)) => {
                assert!(why.contains("outside the bounds"), "{solver:?}: {why}")
            }
            other => panic!("{solver:?}: expected NoFeasibleRun, got {other:?}"),
        }
    }
}
