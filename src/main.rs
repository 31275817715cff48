//! `chango` command line: the offline design tools and the service.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};

use chango::engine::design::{design, DesignOptions, DesignResult, Solver, SolverKind};
use chango::engine::environment;
use chango::engine::flight::adjust;
use chango::engine::flight::chi_table::ChiTable;
use chango::engine::flight::fly::fly_table;
use chango::engine::flight::sim::{simulate, Guidance, NoRecorder, RunOptions};
use chango::engine::models::case::Case;
use chango::engine::models::model::Model;
use chango::engine::montecarlo::{self, Dispersions, MonteCarlo, SetSpec, Summary};
use chango::engine::reference::MissionData;
use chango::plot;

#[derive(Parser)]
#[command(
    name = "chango",
    version,
    about = "Day-of-launch Chi Table design for the SLS boost stage"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Where a case comes from: a case file, or the embedded reference mission
/// on a month's mean environment.
#[derive(Args, Clone)]
struct CaseSource {
    /// Case file (MODEL.md §12). Without it: the embedded reference mission.
    case: Option<PathBuf>,
    /// Month (1-12) of the reference mission's mean environment.
    #[arg(long, default_value_t = 1)]
    month: u8,
    /// PMBT \[deg F\] (default: the case's, or the reference month's).
    #[arg(long)]
    pmbt: Option<f64>,
    /// A balloon sounding (University of Wyoming TEXT:LIST, whitespace
    /// columns with a header, or JSON levels) prepared onto the reference
    /// mission's month (MODEL.md §11). Not with a case file.
    #[arg(long)]
    sounding: Option<PathBuf>,
}

impl CaseSource {
    fn load(&self) -> Result<Case> {
        let mut case = match (&self.case, &self.sounding) {
            (Some(_), Some(_)) => bail!("--sounding prepares an environment for the reference mission; a case file already has one"),
            (Some(p), None) => read_case(p)?,
            (None, Some(s)) => {
                let text = std::fs::read_to_string(s).with_context(|| format!("reading {}", s.display()))?;
                let mut measured = if text.trim_start().starts_with('{') {
                    environment::parse_measured_json(&text)?
                } else {
                    environment::parse_sounding_text(&text)?
                };
                if let serde_json::Value::Object(p) = &mut measured.provenance {
                    p.insert("file".into(), serde_json::json!(s.display().to_string()));
                }
                MissionData::reference().case_for_profile(self.month, &measured, self.pmbt, None)?
            }
            (None, None) => MissionData::reference().case_for_month(self.month, None)?,
        };
        if let Some(p) = self.pmbt {
            case.environment.pmbt_f = p;
        }
        Ok(case)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run one simulation at a design point and print events and separation state.
    Simulate {
        #[command(flatten)]
        source: CaseSource,
        /// Launch azimuth \[deg\] (default: the case's initial guess).
        #[arg(long)]
        azimuth: Option<f64>,
        /// Initial pitchover rate \[deg/s\] (default: the case's initial guess).
        #[arg(long = "pitch-rate")]
        pitch_rate: Option<f64>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Design a Chi Table; writes result.json and chi_table.csv.
    Design {
        #[command(flatten)]
        source: CaseSource,
        /// Minimiser: powell (the heritage method, default) or newton (the
        /// Newton–Broyden root finder from the case's initial guess).
        #[arg(long, default_value = "powell")]
        solver: SolverKind,
        /// Output directory.
        #[arg(short = 'o', long = "out", default_value = "out")]
        out: PathBuf,
    },
    /// Print the complete case file that `design` with the same flags runs.
    Case {
        #[command(flatten)]
        source: CaseSource,
    },
    /// Fly a Chi Table (result.json or CSV) under a case's environment.
    Fly {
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
    },
    /// Apply the launch-slip yaw bias and/or engine-out I-Loads to a table.
    Adjust {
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
    },
    /// Design, then fit the engine-out pitch coefficients (c1, c2).
    FitEngineOut {
        #[command(flatten)]
        source: CaseSource,
    },
    /// Write SVG plots: a Chi Table, an assessment, the design space, the winds.
    Plot {
        #[command(subcommand)]
        plot: PlotCommand,
    },
    /// Run a Monte Carlo set on the reference mission: dispersed designs, each
    /// table flown on a later wind; writes cases.jsonl, summary.json and plots.
    Montecarlo(MonteCarloArgs),
    /// Run the HTTP service (defaults: 127.0.0.1:8080, ./chango.db, the reference mission).
    Serve(chango::service::cli::ServeArgs),
}

#[derive(Args)]
struct MonteCarloArgs {
    /// Number of cases.
    #[arg(long, default_value_t = 2000)]
    cases: u32,
    /// Set seed: case i draws from (seed, i) alone.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Month (1-12): RRA statistics, mean profile and nominal PMBT.
    #[arg(long, default_value_t = 1)]
    month: u8,
    /// Minimiser of every design: powell or newton (warm-started from the
    /// nominal design).
    #[arg(long, default_value = "powell")]
    solver: SolverKind,
    /// Dispersions as JSON (file), overriding the defaults field by field.
    #[arg(long)]
    dispersions: Option<PathBuf>,
    /// Threads (default: available cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run (and print) only this case; with --write-case, write its two
    /// case files instead.
    #[arg(long = "case")]
    case_index: Option<u32>,
    /// With --case: write design_case.json and flight_case.json to the
    /// output directory.
    #[arg(long = "write-case")]
    write_case: bool,
    /// Output directory.
    #[arg(short = 'o', long = "out", default_value = "montecarlo")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum PlotCommand {
    /// Roll, pitch, yaw and throttle against delta altitude, events marked.
    Table {
        /// Table: a design result JSON or a flight-table CSV.
        table: PathBuf,
        /// Another table drawn dashed over it (e.g. the previous version).
        #[arg(long)]
        compare: Option<PathBuf>,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "chi_table.svg")]
        out: PathBuf,
    },
    /// alpha_t and q*alpha_t against time: the table flown on its design
    /// case and on a newer balloon's case.
    Assessment {
        /// The case the table was designed on.
        case: PathBuf,
        /// Table: a design result JSON or a flight-table CSV.
        table: PathBuf,
        /// The newer balloon's case (e.g. from `chango case --sounding`).
        #[arg(long)]
        newer: PathBuf,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "assessment.svg")]
        out: PathBuf,
    },
    /// Design with the evaluated points recorded, then J over a grid
    /// around the solution: filled log contours with the Powell path.
    DesignSpace {
        #[command(flatten)]
        source: CaseSource,
        /// Grid points per axis.
        #[arg(long, default_value_t = 41)]
        grid: usize,
        /// Threads for the grid (default: available cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "design_space.svg")]
        out: PathBuf,
    },
    /// North and east wind against altitude: measured, monthly mean, prepared.
    Winds {
        /// Case file (its prepared wind and the mission's monthly mean).
        case: PathBuf,
        /// The balloon sounding the case was prepared from (measured levels).
        #[arg(long)]
        sounding: Option<PathBuf>,
        /// Top of the plot \[km\].
        #[arg(long = "top-km", default_value_t = 60.0)]
        top_km: f64,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "winds.svg")]
        out: PathBuf,
    },
}

fn read_sounding(s: &Path) -> Result<environment::MeasuredProfile> {
    let text = std::fs::read_to_string(s).with_context(|| format!("reading {}", s.display()))?;
    Ok(if text.trim_start().starts_with('{') {
        environment::parse_measured_json(&text)?
    } else {
        environment::parse_sounding_text(&text)?
    })
}

fn write_svg(out: &Path, svg: &str) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(out, svg).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {} ({} bytes)", out.display(), svg.len());
    Ok(())
}

fn case_label(case: &Case) -> String {
    let p = case.environment.provenance.as_ref();
    let get = |k: &str| {
        p.and_then(|p| p.get(k))
            .and_then(|v| v.as_str().map(str::to_string))
    };
    let month = p
        .and_then(|p| p.get("month"))
        .and_then(|v| v.as_u64())
        .map(|m| format!("month {m}"));
    get("station")
        .or_else(|| get("file"))
        .or(month)
        .or_else(|| get("source"))
        .unwrap_or_else(|| "case".to_string())
}

fn run_plot(cmd: PlotCommand) -> Result<()> {
    match cmd {
        PlotCommand::Table {
            table,
            compare,
            out,
        } => {
            let t = read_table(&table)?;
            let c = compare.as_deref().map(read_table).transpose()?;
            let main = plot::LabelledTable {
                label: table.display().to_string(),
                table: &t,
            };
            let other = match (&compare, &c) {
                (Some(p), Some(ct)) => Some(plot::LabelledTable {
                    label: p.display().to_string(),
                    table: ct,
                }),
                _ => None,
            };
            let svg = plot::chi_table_svg("Chi Table", &main, other.as_ref());
            write_svg(&out, &svg)?;
        }
        PlotCommand::Assessment {
            case,
            table,
            newer,
            out,
        } => {
            let design_case = read_case(&case)?;
            let newer_case = read_case(&newer)?;
            let t = read_table(&table)?;
            let t0 = Instant::now();
            let a = fly_table(&Model::from_case(&design_case)?, &t, None)?;
            let b = fly_table(&Model::from_case(&newer_case)?, &t, None)?;
            println!(
                "flew the table twice in {:.3} s",
                t0.elapsed().as_secs_f64()
            );
            let svg = plot::assessment_svg(
                "Assessment: the table on its design environment and a newer balloon",
                &[
                    plot::LabelledFlight {
                        label: format!("design environment ({})", case_label(&design_case)),
                        report: &a,
                    },
                    plot::LabelledFlight {
                        label: format!("newer balloon ({})", case_label(&newer_case)),
                        report: &b,
                    },
                ],
            );
            write_svg(&out, &svg)?;
        }
        PlotCommand::DesignSpace {
            source,
            grid,
            threads,
            out,
        } => {
            if !(2..=401).contains(&grid) {
                bail!("--grid must be 2..=401 (got {grid})");
            }
            let case = source.load()?;
            let model = Model::from_case(&case)?;
            let t0 = Instant::now();
            let run = design(
                &model,
                DesignOptions {
                    trace_points: true,
                    ..Default::default()
                },
                |_| std::ops::ControlFlow::Continue(()),
            )?;
            let t_design = t0.elapsed().as_secs_f64();
            let r = &run.result;
            let sol = [r.solution.launch_azimuth_deg, r.solution.pitch_rate_deg_s];
            let path = run.trace.unwrap_or_default();
            let b = &case.mission.bounds;
            let window = plot::design_space_window(
                sol,
                &path,
                [0.5, 0.02],
                [b.launch_azimuth_deg, b.pitch_rate_deg_s],
            );
            let threads = threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let t1 = Instant::now();
            let ds = plot::evaluate_design_space(&model, window, grid, threads, sol, path);
            let t_grid = t1.elapsed().as_secs_f64();
            let title = format!(
                "Design space: cost J over (launch azimuth, pitch rate), {}",
                case_label(&case)
            );
            let svg = plot::design_space_svg(&title, &ds);
            println!(
                "design: {} iterations, {} evaluations, cost {:.3e}, {:.3} s; grid {}x{} over azimuth [{:.3}, {:.3}] deg, pitch rate [{:.4}, {:.4}] deg/s on {} threads: {:.3} s; total {:.3} s",
                r.iterations, r.cost_evaluations, r.cost, t_design, grid, grid,
                window[0][0], window[0][1], window[1][0], window[1][1], threads, t_grid,
                t0.elapsed().as_secs_f64()
            );
            write_svg(&out, &svg)?;
        }
        PlotCommand::Winds {
            case,
            sounding,
            top_km,
            out,
        } => {
            if !(top_km.is_finite() && top_km > 0.0) {
                bail!("--top-km must be positive (got {top_km})");
            }
            let c = read_case(&case)?;
            let mut profiles = Vec::new();
            if let Some(s) = &sounding {
                let m = read_sounding(s)?;
                let n_g = environment::PrepareParams::from_mission(&c.mission).geoid_undulation_m;
                profiles.push(plot::WindProfile::measured("measured (balloon)", &m, n_g));
            }
            if let Some(mm) = &c.mission.monthly_mean {
                profiles.push(plot::WindProfile::mean("monthly mean", mm));
            }
            profiles.push(plot::WindProfile::prepared(
                "prepared (design)",
                &c.environment.wind,
            ));
            let svg = plot::winds_svg(
                &format!("Winds: {}", case_label(&c)),
                &profiles,
                top_km * 1000.0,
            );
            write_svg(&out, &svg)?;
        }
    }
    Ok(())
}

fn read_case(p: &Path) -> Result<Case> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    Case::from_json(&text).with_context(|| format!("case {}", p.display()))
}

fn read_table(p: &Path) -> Result<ChiTable> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    if text.trim_start().starts_with('{') || text.trim_start().starts_with('[') {
        let v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}", p.display()))?;
        let t = if let Some(t) = v.get("chi_table") {
            serde_json::from_value::<ChiTable>(t.clone())?
        } else {
            serde_json::from_value::<ChiTable>(v)?
        };
        t.validate()?;
        Ok(t)
    } else {
        Ok(ChiTable::from_csv(&text)?)
    }
}

fn print_design_summary(r: &DesignResult, wall_s: f64) {
    println!(
        "solution: launch azimuth {:.6} deg, pitch rate {:.6} deg/s",
        r.solution.launch_azimuth_deg, r.solution.pitch_rate_deg_s
    );
    println!(
        "{}: {} iterations, {} cost evaluations, final cost {:.3e}, {}",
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

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve(args) => chango::service::cli(args)?,
        Command::Plot { plot } => run_plot(plot)?,
        Command::Simulate {
            source,
            azimuth,
            pitch_rate,
            json,
        } => {
            let case = source.load()?;
            let model = Model::from_case(&case)?;
            let g = &case.mission.initial_guess;
            let az = azimuth.unwrap_or(g.launch_azimuth_deg);
            let pr = pitch_rate.unwrap_or(g.pitch_rate_deg_s);
            let t0 = Instant::now();
            let out = simulate(
                &model,
                Guidance::Phases {
                    launch_azimuth_deg: az,
                    pitch_rate_deg_s: pr,
                },
                &RunOptions::default(),
                &mut NoRecorder,
            )?;
            let wall = t0.elapsed().as_secs_f64();
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "launch_azimuth_deg": az, "pitch_rate_deg_s": pr,
                        "events": out.events, "separation": out.separation,
                        "derivative_evaluations": out.derivative_evaluations,
                    }))?
                );
            } else {
                println!("design point: launch azimuth {az} deg, pitch rate {pr} deg/s");
                for e in &out.events {
                    println!(
                        "  {:<20} t = {:10.6} s since ignition, {:10.6} s since liftoff, dh {:10.3} m",
                        e.event.name(),
                        e.time_s,
                        e.time_since_liftoff_s,
                        e.delta_altitude_m
                    );
                }
                let s = &out.separation;
                println!(
                    "separation: hdot {:.4} m/s, heading {:.6} deg, h {:.1} m (dh {:.1} ft), v_rel {:.2} m/s, v_inertial {:.2} m/s, fpa {:.3} deg, Mach {:.3}, q {:.1} Pa, mass {:.0} kg",
                    s.altitude_rate_m_s, s.heading_deg, s.altitude_m, s.delta_altitude_ft,
                    s.earth_relative_speed_m_s, s.inertial_speed_m_s, s.flight_path_angle_deg,
                    s.mach, s.dynamic_pressure_pa, s.mass_kg
                );
                println!(
                    "wall time: {:.3} ms ({} derivative evaluations)",
                    wall * 1e3,
                    out.derivative_evaluations
                );
            }
        }
        Command::Montecarlo(args) => run_montecarlo(args)?,
        Command::Design {
            source,
            solver,
            out,
        } => {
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
            println!(
                "wrote {}/result.json, chi_table.csv, case.json",
                out.display()
            );
        }
        Command::Case { source } => {
            println!("{}", source.load()?.to_json_pretty());
        }
        Command::Fly {
            case,
            table,
            engine_out_s,
            json,
        } => {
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
        }
        Command::Adjust {
            table,
            slip_min,
            engine_out_s,
            case,
            month,
            csv,
        } => {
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
                let (adj, dh) =
                    adjust::engine_out_table(&model, &t, teo, &case.mission.engine_out)?;
                eprintln!("engine out at {teo} s since liftoff: dh_eo = {dh:.3} ft");
                t = adj;
            }
            if csv {
                print!("{}", t.to_csv());
            } else {
                println!("{}", serde_json::to_string_pretty(&t)?);
            }
        }
        Command::FitEngineOut { source } => {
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
        }
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(match e.downcast_ref::<std::io::Error>() {
            Some(_) => 74,
            None => 2,
        });
    }
}

/// A progress line on stderr: cases done, rate, time left. Redrawn in place
/// on a terminal (at most 10 times a second), one line per 10 % otherwise.
struct ProgressBar {
    total: u32,
    start: Instant,
    tty: bool,
    state: std::sync::Mutex<(u32, Instant, u32)>,
}

impl ProgressBar {
    fn new(total: u32) -> ProgressBar {
        use std::io::IsTerminal;
        let now = Instant::now();
        ProgressBar {
            total,
            start: now,
            tty: std::io::stderr().is_terminal(),
            state: std::sync::Mutex::new((0, now, 0)),
        }
    }

    fn tick(&self) {
        let mut st = self
            .state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        st.0 += 1;
        let done = st.0;
        let now = Instant::now();
        let decile = done * 10 / self.total.max(1);
        let due = if self.tty {
            now.duration_since(st.1).as_millis() >= 100 || done == self.total
        } else {
            decile > st.2
        };
        if !due {
            return;
        }
        st.1 = now;
        st.2 = decile;
        let elapsed = now.duration_since(self.start).as_secs_f64();
        let rate = f64::from(done) / elapsed.max(1e-9);
        let left = f64::from(self.total - done) / rate.max(1e-9);
        const WIDTH: u32 = 30;
        let filled = (done * WIDTH / self.total.max(1)) as usize;
        let bar = format!(
            "[{}{}] {done}/{} cases, {rate:.1} cases/s, {left:.0} s left",
            "#".repeat(filled),
            ".".repeat(WIDTH as usize - filled),
            self.total
        );
        if self.tty {
            eprint!("\r{bar}");
            if done == self.total {
                eprintln!();
            }
        } else {
            eprintln!("{bar}");
        }
    }
}

fn run_montecarlo(args: MonteCarloArgs) -> Result<()> {
    let dispersions = match &args.dispersions {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            chango::engine::models::case::parse_json::<Dispersions>(&text)
                .with_context(|| format!("dispersions file {}", p.display()))?
        }
        None => Dispersions::default(),
    };
    let spec = SetSpec {
        cases: args.cases,
        seed: args.seed,
        month: args.month,
        solver: args.solver,
        dispersions,
    };
    let t_prep = Instant::now();
    let mc = MonteCarlo::prepare(&MissionData::reference(), spec.clone())?;
    let prep_s = t_prep.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out)?;
    if let Some(i) = args.case_index {
        if i >= spec.cases {
            bail!("--case {i}: must be below --cases ({})", spec.cases);
        }
        if args.write_case {
            let (design_case, flight_case, _) = mc.cases_of(i);
            std::fs::write(
                args.out.join("design_case.json"),
                design_case.to_json_pretty(),
            )?;
            std::fs::write(
                args.out.join("flight_case.json"),
                flight_case.to_json_pretty(),
            )?;
            println!(
                "wrote {}/design_case.json and flight_case.json (case {i} of seed {})",
                args.out.display(),
                spec.seed
            );
        } else {
            let t0 = Instant::now();
            let outcome = mc.run_case(i);
            println!("{}", serde_json::to_string_pretty(&outcome)?);
            println!("wall time: {:.3} s", t0.elapsed().as_secs_f64());
        }
        return Ok(());
    }
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let n = mc.nominal_solution();
    eprintln!(
        "monte carlo: {} cases, seed {}, month {}, solver {}, {threads} threads; nominal azimuth {:.4} deg, pitch rate {:.5} deg/s (prepared in {prep_s:.2} s)",
        spec.cases,
        spec.seed,
        spec.month,
        spec.solver.as_str(),
        n.launch_azimuth_deg,
        n.pitch_rate_deg_s
    );
    let bar = ProgressBar::new(spec.cases);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let t0 = Instant::now();
    let outcomes = montecarlo::run_cases(&mc, 0..spec.cases, threads, &cancel, |_| bar.tick());
    let wall_s = t0.elapsed().as_secs_f64();
    let mut summary = Summary::of(&spec, n, &outcomes);
    summary.wall_time_s = Some(wall_s);

    let mut jsonl = String::new();
    for o in &outcomes {
        jsonl.push_str(&serde_json::to_string(o)?);
        jsonl.push('\n');
    }
    std::fs::write(args.out.join("cases.jsonl"), jsonl)?;
    std::fs::write(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    let label = format!(
        "{} cases, seed {}, month {}, {}",
        spec.cases,
        spec.seed,
        spec.month,
        spec.solver.as_str()
    );
    std::fs::write(
        args.out.join("iterations.svg"),
        plot::montecarlo::iteration_histogram_svg(&format!("Iterations: {label}"), &summary),
    )?;
    std::fs::write(
        args.out.join("separation_errors.svg"),
        plot::montecarlo::separation_error_scatter_svg(
            &format!("Separation errors: {label}"),
            &outcomes,
        ),
    )?;
    std::fs::write(
        args.out.join("alpha_peaks.svg"),
        plot::montecarlo::alpha_peak_distribution_svg(
            &format!("Second-wind flight peaks: {label}"),
            &outcomes,
        ),
    )?;
    print_montecarlo_summary(&summary, wall_s);
    println!(
        "wrote {}/cases.jsonl, summary.json, iterations.svg, separation_errors.svg, alpha_peaks.svg",
        args.out.display()
    );
    Ok(())
}

fn print_montecarlo_summary(s: &Summary, wall_s: f64) {
    println!(
        "converged: {}/{} ({:.2} %), designed {}, solutions on a bound {}",
        s.converged,
        s.recorded,
        100.0 * s.convergence_rate,
        s.designed,
        s.on_bound
    );
    let hist: Vec<String> = s
        .iteration_histogram
        .iter()
        .map(|b| format!("{}: {}", b.iterations, b.count))
        .collect();
    println!("iterations histogram: {}", hist.join(", "));
    let line = |name: &str, p: &Option<montecarlo::Percentiles>| match p {
        Some(p) => println!(
            "{name:<34} p50 {:<11.4e} p90 {:<11.4e} p99 {:<11.4e} max {:.4e}",
            p.p50, p.p90, p.p99, p.max
        ),
        None => println!("{name:<34} (none)"),
    };
    line("cost evaluations", &s.cost_evaluations);
    line(
        "design |hdot error| [m/s]",
        &s.separation_altitude_rate_error_m_s,
    );
    line(
        "design |heading error| [deg]",
        &s.separation_heading_error_deg,
    );
    line("flight alpha_t peak [deg]", &s.flight_alpha_total_peak_deg);
    line(
        "flight gravity-turn alpha_t [deg]",
        &s.flight_gravity_turn_alpha_total_peak_deg,
    );
    line(
        "flight q*alpha_t peak [Pa deg]",
        &s.flight_q_alpha_total_peak_pa_deg,
    );
    line(
        "flight |hdot error| [m/s]",
        &s.flight_altitude_rate_error_m_s,
    );
    line("flight |heading error| [deg]", &s.flight_heading_error_deg);
    for f in s.failures.iter().take(20) {
        println!("not converged: case {}: {}", f.index, f.reason);
    }
    if s.failures.len() > 20 {
        println!("… {} more in summary.json", s.failures.len() - 20);
    }
    println!(
        "wall time: {wall_s:.2} s ({:.1} ms per case)",
        1e3 * wall_s / f64::from(s.recorded.max(1))
    );
}
