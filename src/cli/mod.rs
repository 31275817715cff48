//! The `chango` command line, one file per command family; this file
//! parses and dispatches ([`main`]), and holds the helpers the families
//! share. It is part of the library, with `src/main.rs` only calling
//! [`main`], so the binary compiles nothing of its own: a binary crate
//! calling into the library makes its own copies of every generic the
//! calls reach (the simulation loop, the server's futures, the store),
//! 30 s of a fresh release build's critical path.

pub mod design;
pub mod fly;
pub mod montecarlo;
pub mod plot;
pub mod protect;
pub mod serve;
pub mod simulate;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};

use crate::engine::environment;
use crate::engine::flight::chi_table::ChiTable;
use crate::engine::models::case::Case;
use crate::engine::reference::MissionData;

/// Where a case comes from: a case file, or the embedded reference mission
/// on a month's mean environment.
#[derive(Args, Clone)]
pub struct CaseSource {
    /// Case file (docs/MODEL.md §12). Without it: the embedded reference mission.
    case: Option<PathBuf>,
    /// Month (1-12) of the reference mission's mean environment.
    #[arg(long, default_value_t = 1)]
    month: u8,
    /// PMBT \[deg F\] (default: the case's, or the reference month's).
    #[arg(long)]
    pmbt: Option<f64>,
    /// A balloon sounding prepared onto the reference mission's month
    /// (docs/MODEL.md §11), its format told from its content: JSON levels, IEM
    /// RAOB JSON, a Wyoming TEXT:LIST page (HTML or text), IGRA2 station
    /// data, CSV with `name_unit` headers, or whitespace columns. Not with
    /// a case file.
    #[arg(long)]
    sounding: Option<PathBuf>,
    /// Which sounding of a multi-sounding file: the station of an IEM
    /// document (`KTBW`), the date and hour of an IGRA2 header
    /// (`2010 06 01 12`).
    #[arg(long, requires = "sounding")]
    pick: Option<String>,
    /// A wind profiler's winds (a profile that gives winds only, in any
    /// format --sounding takes) put on the --sounding balloon's prepared
    /// environment (docs/MODEL.md §11, chango's choices: the wind
    /// profiler): the balloon's atmosphere, the profiler's winds over its
    /// range, the balloon's outside it, joined over the mission's band.
    #[arg(long, requires = "sounding")]
    profiler: Option<PathBuf>,
}

impl CaseSource {
    /// The case these flags name.
    pub fn load(&self) -> Result<Case> {
        let mut case = match (&self.case, &self.sounding) {
            (Some(_), Some(_)) => bail!("--sounding prepares an environment for the reference mission; a case file already has one"),
            (Some(p), None) => read_case(p)?,
            (None, Some(s)) => {
                let text = std::fs::read_to_string(s).with_context(|| format!("reading {}", s.display()))?;
                let mut measured = environment::parse_profile_text(&text, self.pick.as_deref())
                    .with_context(|| format!("sounding {}", s.display()))?;
                for w in environment::warnings::profile_warnings(&measured) {
                    eprintln!("warning ({}): {}", w.code, w.message);
                }
                if let serde_json::Value::Object(p) = &mut measured.provenance {
                    p.insert("file".into(), serde_json::json!(s.display().to_string()));
                }
                let mut case = MissionData::reference().case_for_profile(self.month, &measured, self.pmbt, None)?;
                if let Some(pf) = &self.profiler {
                    case.environment = profiler_environment(pf, &case)?;
                }
                case
            }
            (None, None) => MissionData::reference().case_for_month(self.month, None)?,
        };
        if let Some(p) = self.pmbt {
            case.environment.pmbt_f = p;
        }
        Ok(case)
    }
}

/// The environment of the wind profiler file `path` on `case`'s balloon
/// environment, with the case mission's N_g, blend fraction and band.
fn profiler_environment(
    path: &Path,
    case: &Case,
) -> Result<crate::engine::models::case::EnvironmentCase> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut winds = environment::parse_profile_text(&text, None)
        .with_context(|| format!("profiler {}", path.display()))?;
    if !winds.is_wind_only() {
        bail!(
            "profiler {}: the profile gives pressure or temperature, so it is a balloon's; \
             a wind profiler's gives winds only",
            path.display()
        );
    }
    for w in environment::warnings::profile_warnings(&winds) {
        eprintln!("warning (profiler, {}): {}", w.code, w.message);
    }
    if let serde_json::Value::Object(p) = &mut winds.provenance {
        p.insert("file".into(), serde_json::json!(path.display().to_string()));
    }
    let env = environment::prepare_profiler_environment(
        &winds,
        &case.environment,
        &environment::MeanSource::from_mission(&case.mission),
        &environment::PrepareParams::from_mission(&case.mission),
        case.environment.pmbt_f,
    )
    .with_context(|| format!("profiler {}", path.display()))?;
    Ok(env)
}

/// A case file.
pub fn read_case(p: &Path) -> Result<Case> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    Case::from_json(&text).with_context(|| format!("case {}", p.display()))
}

/// A Chi Table: a design result JSON, a table JSON or a flight-table CSV.
pub fn read_table(p: &Path) -> Result<ChiTable> {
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

#[derive(Subcommand)]
enum Command {
    /// Run one simulation at a design point and print events and separation state.
    Simulate(simulate::SimulateArgs),
    /// Design a Chi Table; writes result.json and chi_table.csv.
    Design(design::DesignArgs),
    /// Print the complete case file that `design` with the same flags runs.
    Case {
        #[command(flatten)]
        source: CaseSource,
    },
    /// Fly a Chi Table (result.json or CSV) under a case's environment,
    /// optionally slip-adjusted and with an engine out (the engine-out
    /// flight of docs/MODEL.md §9: the table up to t_eo, the modified table after).
    Fly(fly::FlyArgs),
    /// Apply the launch-slip yaw bias and/or engine-out I-Loads to a table
    /// (the table as the flight software holds it after the engine out).
    Adjust(fly::AdjustArgs),
    /// Design, then fit the engine-out pitch coefficients (c1, c2) over
    /// engine-out cases, each flown as the engine-out flight.
    FitEngineOut(fly::FitEngineOutArgs),
    /// Write SVG plots: a Chi Table, an assessment, the design space, the winds.
    Plot {
        #[command(subcommand)]
        plot: plot::PlotCommand,
    },
    /// Run a Monte Carlo set on the reference mission: dispersed designs, each
    /// table flown on a later wind; writes cases.jsonl, summary.json and plots.
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Fly a Chi Table on wind changes drawn from a balloon until launch: the statistical load check (docs/MODEL.md §10).
    Protect(protect::ProtectArgs),
    /// Run the HTTP service (defaults: 127.0.0.1:8080, ./chango.db, the reference mission).
    Serve(serve::ServeArgs),
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Design(args) => design::run(args),
        Command::Case { source } => design::run_case(source),
        Command::Fly(args) => fly::run_fly(args),
        Command::Adjust(args) => fly::run_adjust(args),
        Command::FitEngineOut(args) => fly::run_fit_engine_out(args),
        Command::Plot { plot } => plot::run(plot),
        Command::Montecarlo(args) => montecarlo::run(args),
        Command::Protect(args) => protect::run(args),
        Command::Serve(args) => serve::run(args),
    }
}

/// The `chango` command line: parse the arguments, run the command, and
/// exit with 2 on an error (74 on an I/O error), the message on stderr.
pub fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(match e.downcast_ref::<std::io::Error>() {
            Some(_) => 74,
            None => 2,
        });
    }
}
