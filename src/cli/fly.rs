//! `chango fly`, `chango adjust` and `chango fit-engine-out`: flying a Chi
//! Table, adjusting it for a launch slip or an engine out, and fitting the
//! engine-out pitch coefficients.
//!
//! Every engine-out flight here is docs/MODEL.md §9's: the table as given (after
//! any launch-slip bias) up to t_eo; at t_eo one core engine stops and the
//! table modified at the flight's dh there is flown. `--unmodified-table`
//! is the what-if that keeps the table unmodified after the engine out.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::engine::design::engine_out_fit::{
    default_engine_out_times_s, fit_engine_out, EngineOutFit, FitOptions, FitSolver,
};
use crate::engine::design::{design, DesignOptions};
use crate::engine::flight::adjust;
use crate::engine::flight::fly::{engine_out_table, fly_table, EngineOut, EngineOutTable};
use crate::engine::flight::verdict::{load_verdict, LoadVerdict, RangeQuantity, Verdict};
use crate::engine::models::case::{Case, EngineOutCase};
use crate::engine::models::model::Model;
use crate::engine::reference::MissionData;

use super::{check_case_then_table, read_case, read_table, CaseSource};

// The flags of `chango fly` (its help text is on the subcommand).
#[derive(Args)]
pub struct FlyArgs {
    /// Case file.
    case: PathBuf,
    /// Table: a design result JSON or a flight-table CSV.
    table: PathBuf,
    /// Apply the launch-slip yaw bias for this slip in minutes first
    /// (docs/MODEL.md §8); the engine-out flight then starts from that table.
    #[arg(long = "slip-min", allow_negative_numbers = true)]
    slip_min: Option<f64>,
    /// One core engine lost at this time since liftoff in s: flies the
    /// engine-out flight of docs/MODEL.md §9 — the table as given up to then;
    /// from then on the table modified at the flight's delta altitude there
    /// (throttle n/(n-1) capped at the maximum, pitch + c1 x + c2 x^2 with
    /// the case's coefficients, or --fit's).
    #[arg(long = "engine-out-s", allow_negative_numbers = true)]
    engine_out_s: Option<f64>,
    /// With --engine-out-s: a what-if that loses the engine but flies the
    /// table unmodified after it (no throttle or pitch I-Loads).
    #[arg(long = "unmodified-table", requires = "engine_out_s")]
    unmodified_table: bool,
    /// With --engine-out-s: take (c1, c2) from this `chango fit-engine-out
    /// --json` output instead of the case's mission.engine_out.
    #[arg(long, requires = "engine_out_s", conflicts_with = "unmodified_table")]
    fit: Option<PathBuf>,
    /// Judge the flight against this mission data file's `load_limits`
    /// (default: the embedded reference mission's).
    #[arg(long = "limits-from")]
    limits_from: Option<PathBuf>,
    /// Print the full report (with histories and `load_verdict`) as JSON.
    #[arg(long)]
    json: bool,
}

// The flags of `chango adjust` (its help text is on the subcommand).
#[derive(Args)]
pub struct AdjustArgs {
    /// Table: a design result JSON or a flight-table CSV.
    table: PathBuf,
    /// Launch slip in minutes.
    #[arg(long = "slip-min", allow_negative_numbers = true)]
    slip_min: Option<f64>,
    /// Engine out at this time since liftoff in s: prints the table as the
    /// flight software holds it after the engine out (modified at the dh of
    /// the flight of the — slip-adjusted — table at that time). Flying that
    /// table from liftoff is NOT the engine-out flight; `chango fly
    /// --engine-out-s` is.
    #[arg(long = "engine-out-s", allow_negative_numbers = true)]
    engine_out_s: Option<f64>,
    /// With --engine-out-s: (c1, c2) from this `chango fit-engine-out
    /// --json` output instead of the case's.
    #[arg(long, requires = "engine_out_s")]
    fit: Option<PathBuf>,
    /// The case the table was designed on (default: the reference mission).
    #[arg(long = "case")]
    case: Option<PathBuf>,
    /// Month of the reference mission when no case is given.
    #[arg(long, default_value_t = 1)]
    month: u8,
    /// Write CSV instead of JSON.
    #[arg(long)]
    csv: bool,
}

// The flags of `chango fit-engine-out` (its help text is on the subcommand).
#[derive(Args)]
pub struct FitEngineOutArgs {
    #[command(flatten)]
    source: CaseSource,
    /// Solver: lm (Levenberg–Marquardt on the stacked residuals, scaled by
    /// the heritage steps; the default) or powell (the heritage Powell on
    /// the summed cost; slow).
    #[arg(long, default_value = "lm")]
    solver: FitSolver,
    /// Engine-out times since liftoff in s, comma-separated (default: every
    /// 10 s from 10 s after liftoff to 10 s before separation).
    // A list such as -10,20 is not a negative number, so it needs hyphen
    // values to be taken as the flag's value (the range check is the fit's).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    times: Option<Vec<f64>>,
    /// Worker threads flying the cases (default: available cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the fit as one JSON object on stdout (progress stays on stderr).
    #[arg(long)]
    json: bool,
}

/// (c1, c2) of a `fit-engine-out --json` output.
fn read_fit(p: &Path) -> Result<EngineOutCase> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    let fit: EngineOutFit =
        serde_json::from_str(&text).with_context(|| format!("fit {}", p.display()))?;
    Ok(fit.coefficients())
}

fn coefficients(case: &Case, fit: Option<&Path>) -> Result<EngineOutCase> {
    Ok(match fit {
        Some(p) => read_fit(p)?,
        None => case.mission.engine_out,
    })
}

/// Fly a table under a case's environment and print its peaks and separation.
pub fn run_fly(args: FlyArgs) -> Result<()> {
    check_case_then_table("chango fly", &args.case, &args.table)?;
    let case = read_case(&args.case)?;
    let model = Model::from_case(&case)?;
    let mut table = read_table(&args.table)?;
    if let Some(s) = args.slip_min {
        table = adjust::apply_slip(&table, case.mission.launch_slip_yaw_bias.as_ref(), s)?;
    }
    let engine_out = match args.engine_out_s {
        Some(t) => Some(EngineOut {
            since_liftoff_s: t,
            coefficients: coefficients(&case, args.fit.as_deref())?,
            table: if args.unmodified_table {
                EngineOutTable::Unmodified
            } else {
                EngineOutTable::Modified
            },
        }),
        None => None,
    };
    let t0 = Instant::now();
    let rep = fly_table(&model, &table, engine_out.as_ref())?;
    let wall = t0.elapsed().as_secs_f64();
    let limits = match &args.limits_from {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let data: MissionData = crate::engine::models::case::parse_json(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            data.check()
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            data.load_limits
        }
        None => MissionData::reference().load_limits,
    };
    let verdict = load_verdict(&rep.history, &limits);
    if args.json {
        let mut v = serde_json::to_value(&rep)?;
        v["load_verdict"] = serde_json::to_value(&verdict)?;
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    if let Some(s) = args.slip_min {
        println!("launch slip {s} min: yaw bias applied from pitchover start");
    }
    match &rep.engine_out {
        Some(eo) => match (eo.table, eo.coefficients) {
            (EngineOutTable::Modified, Some(c)) => println!(
                "engine out at {} s since liftoff (dh_eo {:.3} ft): the table up to it, then the modified table (c1 {:e} deg/ft, c2 {:e} deg/ft^2)",
                eo.since_liftoff_s, eo.delta_altitude_ft, c.c1_deg_per_ft, c.c2_deg_per_ft2
            ),
            _ => println!(
                "engine out at {} s since liftoff (dh_eo {:.3} ft): WHAT-IF, the table flown UNMODIFIED after it",
                eo.since_liftoff_s, eo.delta_altitude_ft
            ),
        },
        None => println!("all engines: the table as given"),
    }
    let p = &rep.peaks;
    println!(
        "peaks (largest magnitude, signed): alpha {:+.4} deg at {:.2} s, beta {:+.4} deg at {:.2} s; alpha_t {:.4} deg at {:.2} s",
        p.alpha_deg.value, p.alpha_deg.time_since_liftoff_s, p.beta_deg.value,
        p.beta_deg.time_since_liftoff_s, p.alpha_total_deg.value, p.alpha_total_deg.time_since_liftoff_s
    );
    println!(
        "       q {:.1} Pa at {:.2} s, q*alpha_t {:.1} Pa deg at {:.2} s",
        p.dynamic_pressure_pa.value,
        p.dynamic_pressure_pa.time_since_liftoff_s,
        p.q_alpha_total_pa_deg.value,
        p.q_alpha_total_pa_deg.time_since_liftoff_s
    );
    let s = &rep.separation;
    println!(
        "separation: t {:.3} s, hdot {:.4} m/s, heading {:.6} deg, h {:.1} m",
        s.time_since_liftoff_s, s.altitude_rate_m_s, s.heading_deg, s.altitude_m
    );
    print_verdict(&verdict);
    println!("wall time: {:.3} ms", wall * 1e3);
    Ok(())
}

fn print_verdict(v: &LoadVerdict) {
    for i in &v.indicators {
        let range = match i.range_quantity {
            RangeQuantity::Mach => format!("Mach {}-{}", i.range[0], i.range[1]),
            RangeQuantity::DeltaAltitudeM => format!("dh {}-{} m", i.range[0], i.range[1]),
        };
        match (i.peak, i.margin_pct) {
            (Some(p), Some(m)) => println!(
                "load {:<21} peak {:.4} at {:.2} s (dh {:.0} m, Mach {:.3}), limit {} in {range}: margin {:+.1} %",
                i.indicator, p.value, p.time_since_liftoff_s, p.delta_altitude_m, p.mach, i.limit, m
            ),
            _ => println!(
                "load {:<21} never in {range}: not checked (fails), limit {}",
                i.indicator, i.limit
            ),
        }
    }
    match v.verdict {
        Verdict::Go => println!("verdict: GO"),
        Verdict::NoGo => println!("verdict: NO-GO (failed: {})", v.failed.join(", ")),
    }
}

/// Apply the launch-slip yaw bias and/or the engine-out I-Loads to a table.
pub fn run_adjust(args: AdjustArgs) -> Result<()> {
    let AdjustArgs {
        table,
        slip_min,
        engine_out_s,
        fit,
        case,
        month,
        csv,
    } = args;
    if slip_min.is_none() && engine_out_s.is_none() {
        bail!("give --slip-min and/or --engine-out-s");
    }
    let case = match case {
        Some(p) => read_case(&p)?,
        None => MissionData::reference().case_for_month(month, None)?,
    };
    let model = Model::from_case(&case)?;
    let mut t = read_table(&table)?;
    if let Some(s) = slip_min {
        t = adjust::apply_slip(&t, case.mission.launch_slip_yaw_bias.as_ref(), s)?;
    }
    if let Some(teo) = engine_out_s {
        let c = coefficients(&case, fit.as_deref())?;
        let (adj, dh) = engine_out_table(&model, &t, teo, &c)?;
        eprintln!(
            "engine out at {teo} s since liftoff: dh_eo = {dh:.3} ft; the table after it (c1 {:e} deg/ft, c2 {:e} deg/ft^2)",
            c.c1_deg_per_ft, c.c2_deg_per_ft2
        );
        t = adj;
    }
    if csv {
        print!("{}", t.to_csv());
    } else {
        println!("{}", serde_json::to_string_pretty(&t)?);
    }
    Ok(())
}

/// Design, then fit the engine-out pitch coefficients (c1, c2).
pub fn run_fit_engine_out(args: FitEngineOutArgs) -> Result<()> {
    let case = args.source.load()?;
    let model = Model::from_case(&case)?;
    let t0 = Instant::now();
    let run = design(&model, DesignOptions::default(), |_| {
        std::ops::ControlFlow::Continue(())
    })?;
    let design_s = t0.elapsed().as_secs_f64();
    let n_cases = args
        .times
        .as_ref()
        .map_or_else(|| default_engine_out_times_s(&model).len(), Vec::len);
    eprintln!(
        "designed in {design_s:.2} s: azimuth {:.6} deg, pitch rate {:.6} deg/s; fitting (c1, c2) with {} over {n_cases} engine-out cases",
        run.result.solution.launch_azimuth_deg,
        run.result.solution.pitch_rate_deg_s,
        args.solver.as_str(),
    );
    let options = FitOptions {
        solver: args.solver,
        times_s: args.times,
        start: None,
        threads: args.threads.unwrap_or(0),
    };
    let fit = fit_engine_out(&model, &run.result.chi_table, &options, |p| {
        let step = match (p.accepted, p.damping) {
            (Some(a), Some(l)) => format!(
                ", step {}, damping {l:.2e}",
                if a { "accepted" } else { "rejected" }
            ),
            _ => String::new(),
        };
        eprintln!(
            "  iteration {:3}: summed cost {:.6e}, c1 {:.6e} deg/ft, c2 {:.6e} deg/ft^2, {} flights{step}",
            p.iteration,
            p.summed_cost,
            p.coefficients.c1_deg_per_ft,
            p.coefficients.c2_deg_per_ft2,
            p.flights
        );
        std::ops::ControlFlow::Continue(())
    })?;
    eprintln!(
        "fit ({}): c1 {:.6e} deg/ft, c2 {:.6e} deg/ft^2; summed cost {:.6e} (start {:.6e}); {}, stopped: {}; {} iterations, {} flights; fit wall {:.2} s (design {:.2} s)",
        fit.solver.as_str(),
        fit.c1_deg_per_ft,
        fit.c2_deg_per_ft2,
        fit.summed_cost,
        fit.summed_cost_start,
        if fit.converged { "converged" } else { "NOT converged" },
        fit.stop_reason,
        fit.iterations,
        fit.flights,
        fit.wall_s,
        design_s
    );
    if args.json {
        println!("{}", serde_json::to_string(&fit)?);
        return Ok(());
    }
    println!(
        "c1 {:.9e} deg/ft, c2 {:.9e} deg/ft^2 ({}, {}: {})",
        fit.c1_deg_per_ft,
        fit.c2_deg_per_ft2,
        fit.solver.as_str(),
        if fit.converged {
            "converged"
        } else {
            "NOT converged"
        },
        fit.stop_reason
    );
    println!(
        "{:>7} {:>12} {:>12} {:>14} {:>14} {:>12} {:>14} {:>14}",
        "t_eo s",
        "dh_eo ft",
        "cost start",
        "hdot err m/s",
        "head err deg",
        "cost fit",
        "hdot err m/s",
        "head err deg"
    );
    for c in &fit.cases {
        println!(
            "{:>7.1} {:>12.1} {:>12.4e} {:>14.4} {:>14.5} {:>12.4e} {:>14.4} {:>14.5}",
            c.t_eo_s,
            c.dh_eo_ft,
            c.cost_start,
            c.errors_start.altitude_rate_m_s,
            c.errors_start.heading_deg,
            c.cost,
            c.errors.altitude_rate_m_s,
            c.errors.heading_deg
        );
    }
    println!(
        "summed cost {:.6e} (start {:.6e}); {} iterations, {} flights, {:.2} s",
        fit.summed_cost, fit.summed_cost_start, fit.iterations, fit.flights, fit.wall_s
    );
    Ok(())
}
