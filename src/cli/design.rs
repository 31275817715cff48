//! `chango design` and `chango case`: design a Chi Table, or print the case
//! a design with the same flags runs.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;

use crate::engine::design::{design, DesignOptions, DesignResult, Solver, SolverKind};
use crate::engine::models::model::Model;

use super::CaseSource;

// The flags of `chango design` (its help text is on the subcommand).
#[derive(Args)]
pub struct DesignArgs {
    #[command(flatten)]
    source: CaseSource,
    /// Minimiser: powell (the heritage method, default) or newton (the
    /// Newton–Broyden root finder from the case's initial guess).
    #[arg(long, default_value = "powell")]
    solver: SolverKind,
    /// Output directory. A directory that already holds a design's files is
    /// refused unless --force is given.
    #[arg(short = 'o', long = "out", default_value = "out")]
    out: PathBuf,
    /// Overwrite result.json, chi_table.csv and case.json in the output
    /// directory if they are there.
    #[arg(long)]
    force: bool,
}

/// The files `design` writes into its output directory.
const OUTPUT_FILES: [&str; 3] = ["result.json", "chi_table.csv", "case.json"];

/// Design a Chi Table; write result.json, chi_table.csv and case.json.
pub fn run(args: DesignArgs) -> Result<()> {
    let DesignArgs {
        source,
        solver,
        out,
        force,
    } = args;
    if !force {
        if let Some(existing) = OUTPUT_FILES.iter().find(|f| out.join(f).exists()) {
            anyhow::bail!(
                "{} already holds a design ({existing}): pass --force to overwrite it, or -o another directory",
                out.display()
            );
        }
    }
    let case = source.load()?;
    let model = Model::from_case(&case)?;
    let t0 = Instant::now();
    let options = DesignOptions {
        solver: match solver {
            SolverKind::Powell => Solver::Powell,
            SolverKind::Newton => Solver::Newton { start: None },
        },
        ..DesignOptions::default()
    };
    let run = design(&model, options, |_| std::ops::ControlFlow::Continue(()))?;
    let wall = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(&out)?;
    let r = &run.result;
    std::fs::write(out.join("result.json"), serde_json::to_string_pretty(r)?)?;
    std::fs::write(out.join("chi_table.csv"), r.chi_table.to_csv())?;
    std::fs::write(out.join("case.json"), case.to_json_pretty())?;
    print_design_summary(r, wall);
    println!("wrote {}", output_paths(&out, &OUTPUT_FILES));
    Ok(())
}

/// The paths of `files` in `dir`, each whole, comma-separated (`-o out/`
/// gives out/result.json, not out//result.json).
pub(super) fn output_paths(dir: &std::path::Path, files: &[&str]) -> String {
    files
        .iter()
        .map(|f| dir.join(f).display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Print the complete case file that `design` with the same flags runs.
pub fn run_case(source: CaseSource) -> Result<()> {
    println!("{}", source.load()?.to_json_pretty());
    Ok(())
}

fn print_design_summary(r: &DesignResult, wall_s: f64) {
    println!(
        "solution: launch azimuth {:.6} deg, pitch rate {:.6} deg/s",
        r.solution.launch_azimuth_deg, r.solution.pitch_rate_deg_s
    );
    println!(
        "{}: {} iterations, {} cost evaluations, final cost J {:.3e}, {}",
        r.solver.as_str(),
        r.iterations,
        r.cost_evaluations,
        r.cost,
        if r.converged {
            "converged".to_string()
        } else {
            format!("NOT converged ({:?})", r.reason)
        }
    );
    println!(
        "  (J = w_h ((hdot - hdot_d)/hdot_d)^2 + w_psi (heading error/psi_d)^2 at separation: the squared relative miss of the two targets; docs/MODEL.md section 6)"
    );
    println!(
        "separation: t = {:.3} s after liftoff, hdot {:.4} m/s (error {:+.2e}), heading {:.6} deg (error {:+.2e}), h {:.0} m, v_rel {:.1} m/s",
        r.separation.time_since_liftoff_s,
        r.separation.altitude_rate_m_s,
        r.separation_errors.altitude_rate_m_s,
        r.separation.heading_deg,
        r.separation_errors.heading_deg,
        r.separation.altitude_m,
        r.separation.earth_relative_speed_m_s
    );
    println!(
        "chi table: {} rows, sha256 {}",
        r.chi_table.rows.len(),
        r.chi_table_sha256
    );
    println!("wall time: {:.3} s", wall_s);
}
