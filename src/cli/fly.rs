//! `chango fly`, `chango adjust` and `chango fit-engine-out`: flying a Chi
//! Table, adjusting it for a launch slip or an engine out, and fitting the
//! engine-out pitch coefficients.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use clap::Args;

use chango::engine::design::{design, DesignOptions};
use chango::engine::flight::adjust;
use chango::engine::flight::fly::fly_table;
use chango::engine::models::model::Model;
use chango::engine::reference::MissionData;

use super::{read_case, read_table, CaseSource};

// The flags of `chango fly` (its help text is on the subcommand).
#[derive(Args)]
pub struct FlyArgs {
    /// Case file.
    case: PathBuf,
    /// Table: a design result JSON or a flight-table CSV.
    table: PathBuf,
    /// Engine out at this time since liftoff \[s\].
    #[arg(long = "engine-out-s")]
    engine_out_s: Option<f64>,
    /// Print the full report (with histories) as JSON.
    #[arg(long)]
    json: bool,
}

// The flags of `chango adjust` (its help text is on the subcommand).
#[derive(Args)]
pub struct AdjustArgs {
    /// Table: a design result JSON or a flight-table CSV.
    table: PathBuf,
    /// Launch slip \[min\].
    #[arg(long = "slip-min")]
    slip_min: Option<f64>,
    /// Engine out at this time since liftoff \[s\].
    #[arg(long = "engine-out-s")]
    engine_out_s: Option<f64>,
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

/// Fly a table under a case's environment and print its peaks and separation.
pub fn run_fly(args: FlyArgs) -> Result<()> {
    let FlyArgs {
        case,
        table,
        engine_out_s,
        json,
    } = args;
    let case = read_case(&case)?;
    let model = Model::from_case(&case)?;
    let table = read_table(&table)?;
    let t0 = Instant::now();
    let rep = fly_table(&model, &table, engine_out_s)?;
    let wall = t0.elapsed().as_secs_f64();
    if json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        let p = &rep.peaks;
        println!(
            "peaks: |alpha| {:+.4} deg at {:.2} s, |beta| {:+.4} deg at {:.2} s, alpha_t {:.4} deg at {:.2} s",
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
        println!("wall time: {:.3} ms", wall * 1e3);
    }
    Ok(())
}

/// Apply the launch-slip yaw bias and/or the engine-out I-Loads to a table.
pub fn run_adjust(args: AdjustArgs) -> Result<()> {
    let AdjustArgs {
        table,
        slip_min,
        engine_out_s,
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
        let (adj, dh) = adjust::engine_out_table(&model, &t, teo, &case.mission.engine_out)?;
        eprintln!("engine out at {teo} s since liftoff: dh_eo = {dh:.3} ft");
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
pub fn run_fit_engine_out(source: CaseSource) -> Result<()> {
    let case = source.load()?;
    let model = Model::from_case(&case)?;
    let t0 = Instant::now();
    let run = design(&model, DesignOptions::default(), |_| {
        std::ops::ControlFlow::Continue(())
    })?;
    eprintln!(
        "designed: azimuth {:.6} deg, pitch rate {:.6} deg/s; fitting (c1, c2) over {} engine-out cases",
        run.result.solution.launch_azimuth_deg,
        run.result.solution.pitch_rate_deg_s,
        adjust::default_engine_out_times_s(&model).len()
    );
    let fit = adjust::fit_engine_out_with(&model, &run.result.chi_table, None, |p| {
        eprintln!(
            "  iteration {:3}: summed cost {:.6e}, c1 {:.6e} deg/ft, c2 {:.6e} deg/ft^2 ({} evaluations)",
            p.iteration, p.cost, p.coefficients.c1_deg_per_ft, p.coefficients.c2_deg_per_ft2, p.evaluations
        );
        std::ops::ControlFlow::Continue(())
    })?;
    let wall = t0.elapsed().as_secs_f64();
    println!("{}", serde_json::to_string_pretty(&fit)?);
    eprintln!(
        "fit: c1 {:.6e} deg/ft, c2 {:.6e} deg/ft^2; summed cost {:.4e} (with 0,0: {:.4e}); {} iterations, {} evaluations; wall {:.2} s",
        fit.coefficients.c1_deg_per_ft,
        fit.coefficients.c2_deg_per_ft2,
        fit.cost,
        fit.zero_cost,
        fit.iterations,
        fit.cost_evaluations,
        wall
    );
    Ok(())
}
