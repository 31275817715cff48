//! `chango plot`: SVG plots of a Chi Table, an assessment, the design space
//! and the winds.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Subcommand;

use crate::engine::design::{design, DesignOptions};
use crate::engine::environment;
use crate::engine::flight::chi_table::{sha256_hex, ChiTable};
use crate::engine::flight::fly::fly_table;
use crate::engine::flight::verdict::load_verdict;
use crate::engine::models::case::Case;
use crate::engine::models::model::Model;
use crate::plot;

use super::{read_case, read_table, CaseSource};

#[derive(Subcommand)]
pub enum PlotCommand {
    /// Roll, pitch, yaw and throttle against delta altitude, events marked.
    #[command(after_help = "Examples:
  chango plot table out/result.json -o table.svg
  chango plot table out/result.json --compare tampa/chi_table.csv -o compare.svg")]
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
    /// q*alpha_t, q*|beta| and alpha_t against time: the table flown on its
    /// design case and on a newer balloon's case, judged on the newer one
    /// (each limit over its range, the judged peaks, GO or NO-GO).
    #[command(after_help = "Examples:
  chango case --month 1 --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt > newer_case.json
  chango plot assessment out/case.json out/result.json --newer newer_case.json -o assessment.svg")]
    Assessment {
        /// The case the table was designed on.
        case: PathBuf,
        /// Table: a design result JSON or a flight-table CSV.
        table: PathBuf,
        /// The newer balloon's case (e.g. from `chango case --sounding`).
        #[arg(long)]
        newer: PathBuf,
        /// Judge against this mission data file's `load_limits` (default:
        /// the embedded reference mission's).
        #[arg(long = "limits-from")]
        limits_from: Option<PathBuf>,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "assessment.svg")]
        out: PathBuf,
    },
    /// Design with the evaluated points recorded, then J over a grid
    /// around the solution: filled log contours with the Powell path.
    #[command(after_help = "Examples:
  chango plot design-space --month 1 --grid 11 -o ds.svg
  chango plot design-space out/case.json -o ds.svg")]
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
    #[command(after_help = "Examples:
  chango plot winds out/case.json -o winds.svg
  chango plot winds tampa/case.json --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt --top-km 30 -o winds.svg")]
    Winds {
        /// Case file (its prepared wind and the mission's monthly mean).
        case: PathBuf,
        /// The balloon sounding the case was prepared from (measured levels).
        #[arg(long)]
        sounding: Option<PathBuf>,
        /// Top of the plot in km.
        #[arg(long = "top-km", default_value_t = 60.0, allow_negative_numbers = true)]
        top_km: f64,
        /// Draw --sounding even if the case was not prepared from it.
        #[arg(long, requires = "sounding")]
        force: bool,
        /// Output SVG.
        #[arg(short = 'o', long = "out", default_value = "winds.svg")]
        out: PathBuf,
    },
}

fn read_sounding(s: &Path) -> Result<environment::MeasuredProfile> {
    let text = std::fs::read_to_string(s).with_context(|| format!("reading {}", s.display()))?;
    environment::parse_profile_text(&text, None)
        .with_context(|| format!("sounding {}", s.display()))
}

/// Refuse to draw sounding `m` (read from `path`) on a case whose
/// environment was prepared from another file: the environment's
/// provenance records the SHA-256 of the sounding it was prepared from
/// (`measured.sha256`).
fn check_case_sounding(case: &Case, m: &environment::MeasuredProfile, path: &Path) -> Result<()> {
    let expected = case
        .environment
        .provenance
        .as_ref()
        .and_then(|p| p.get("measured"))
        .and_then(|p| p.get("sha256"))
        .and_then(serde_json::Value::as_str);
    let actual = m
        .provenance
        .get("sha256")
        .and_then(serde_json::Value::as_str);
    match (expected, actual) {
        (Some(e), Some(a)) if e == a => Ok(()),
        (Some(e), a) => bail!(
            "--sounding {}: the case was prepared from a sounding with SHA-256 {e}, this file's is {} \
             (--force draws it anyway)",
            path.display(),
            a.unwrap_or("unknown")
        ),
        (None, _) => bail!(
            "--sounding {}: the case's environment records no sounding it was prepared from \
             (prepared on a mean, or before sounding hashes were recorded); --force draws it anyway",
            path.display()
        ),
    }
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

/// The case `chango design` wrote beside a result or table (`case.json` in
/// the same folder), if there is one that parses.
fn case_beside(table: &Path) -> Option<Case> {
    let dir = table.parent()?;
    let text = std::fs::read_to_string(dir.join("case.json")).ok()?;
    Case::from_json(&text).ok()
}

/// The SHA-256 of a table's flight-table CSV: the design result's
/// `chi_table_sha256`, the file's own bytes for a CSV, else the CSV of the
/// table as read.
fn table_sha256(p: &Path, t: &ChiTable) -> Result<String> {
    let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let head = text.trim_start();
    if head.starts_with('{') || head.starts_with('[') {
        let v: Option<serde_json::Value> = serde_json::from_str(&text).ok();
        if let Some(s) = v
            .as_ref()
            .and_then(|v| v.get("chi_table_sha256"))
            .and_then(|s| s.as_str())
        {
            return Ok(s.to_string());
        }
        return Ok(sha256_hex(t.to_csv().as_bytes()));
    }
    Ok(sha256_hex(&bytes))
}

/// Write the plot the subcommand names.
pub fn run(cmd: PlotCommand) -> Result<()> {
    match cmd {
        PlotCommand::Table {
            table,
            compare,
            out,
        } => {
            let t = read_table(&table)?;
            let c = compare.as_deref().map(read_table).transpose()?;
            let case = case_beside(&table);
            let about = case
                .as_ref()
                .map(|c| plot::provenance_about(c.environment.provenance.as_ref(), None))
                .unwrap_or_default();
            let label = |c: Option<&Case>, none: &str| {
                c.and_then(|c| plot::provenance_label(c.environment.provenance.as_ref()))
                    .unwrap_or_else(|| none.to_string())
            };
            let main = plot::LabelledTable {
                label: label(case.as_ref(), "the table"),
                sha256: table_sha256(&table, &t)?,
                table: &t,
            };
            let other = match (&compare, &c) {
                (Some(p), Some(ct)) => Some(plot::LabelledTable {
                    label: label(case_beside(p).as_ref(), "the --compare table"),
                    sha256: table_sha256(p, ct)?,
                    table: ct,
                }),
                _ => None,
            };
            let svg = plot::chi_table_svg("Chi Table", &about, &main, other.as_ref());
            write_svg(&out, &svg)?;
        }
        PlotCommand::Assessment {
            case,
            table,
            newer,
            limits_from,
            out,
        } => {
            super::check_case_then_table("chango plot assessment", &case, &table)?;
            let limits = super::protect::load_limits(limits_from.as_deref())?;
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
            // The verdict the plot draws is the one `chango fly` gives.
            let verdict = load_verdict(&b.history, &limits);
            let figure = plot::AssessmentFigure::of(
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
                1,
            );
            let svg = plot::assessment_svg(&figure, Some(&verdict));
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
            let (iterations, evaluations, cost) = (
                run.result.iterations,
                run.result.cost_evaluations,
                run.result.cost,
            );
            let plot::DesignSpaceFrame {
                solution: sol,
                path,
                window,
            } = plot::design_space_frame(run, &case);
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
                iterations, evaluations, cost, t_design, grid, grid,
                window[0][0], window[0][1], window[1][0], window[1][1], threads, t_grid,
                t0.elapsed().as_secs_f64()
            );
            write_svg(&out, &svg)?;
        }
        PlotCommand::Winds {
            case,
            sounding,
            top_km,
            force,
            out,
        } => {
            if !(top_km.is_finite() && top_km > 0.0) {
                bail!("--top-km must be positive (got {top_km})");
            }
            let c = read_case(&case)?;
            let mut profiles = Vec::new();
            if let Some(s) = &sounding {
                let m = read_sounding(s)?;
                if !force {
                    check_case_sounding(&c, &m, s)?;
                }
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
