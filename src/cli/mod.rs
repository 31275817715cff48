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
pub mod ops;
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
    /// Month (1-12) of the reference mission's mean environment (default:
    /// the sounding's release month, else 1).
    #[arg(long)]
    month: Option<u8>,
    /// PMBT in deg F (default: the case's, or the reference month's).
    #[arg(long, allow_negative_numbers = true)]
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
        self.check()?;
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
                let month = sounding_month(self.month, &measured);
                let mut case = MissionData::reference().case_for_profile(month, &measured, self.pmbt, None)?;
                if let Some(pf) = &self.profiler {
                    case.environment = profiler_environment(pf, &case)?;
                }
                case
            }
            (None, None) => MissionData::reference().case_for_month(self.month.unwrap_or(1), None)?,
        };
        if let Some(p) = self.pmbt {
            case.environment.pmbt_f = p;
        }
        Ok(case)
    }

    /// Check the flags the service checks too, with the same functions
    /// (the PMBT's range: `engine::reference::check_pmbt_f`).
    pub fn check(&self) -> Result<()> {
        if let Some(p) = self.pmbt {
            crate::engine::reference::check_pmbt_f(p)?;
        }
        Ok(())
    }
}

/// The month a sounding is prepared on: `--month` if given (with a warning
/// when it is not the sounding's release month), else the release month
/// (said on stderr), else 1 when the file does not say.
fn sounding_month(given: Option<u8>, measured: &environment::MeasuredProfile) -> u8 {
    let released = environment::release_month(measured);
    match (given, released) {
        (Some(m), Some(r)) if m != r => {
            eprintln!(
                "warning (month): --month {m}, but the sounding was released in month {r}: \
                 it is prepared on month {m}'s mean"
            );
            m
        }
        (Some(m), _) => m,
        (None, Some(r)) => {
            eprintln!("month: {r}, the sounding's release month (--month to choose another)");
            r
        }
        (None, None) => {
            eprintln!(
                "month: 1 (the sounding does not say when it was released; --month to choose)"
            );
            1
        }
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

/// What a JSON or CSV file the commands read holds, told from its content,
/// for the errors that name what was given where something else was wanted.
#[derive(Debug, Clone, PartialEq)]
enum FileKind {
    /// A `chango design` result (an object with `chi_table`).
    DesignResult,
    /// A Chi Table as JSON (an array of rows).
    TableJson,
    /// A flight-table CSV (its header).
    TableCsv,
    /// A case file (an object with `mission` and `environment`).
    Case,
    /// Something else, described (e.g. "a JSON object with fields a, b").
    Other(String),
}

impl FileKind {
    /// What `text` holds.
    fn of(text: &str) -> FileKind {
        let t = text.trim_start();
        if t.starts_with(crate::engine::flight::chi_table::CSV_HEADER) {
            return FileKind::TableCsv;
        }
        if !(t.starts_with('{') || t.starts_with('[')) {
            let first = t
                .lines()
                .next()
                .unwrap_or("")
                .chars()
                .take(40)
                .collect::<String>();
            return FileKind::Other(format!("text starting {first:?}"));
        }
        match serde_json::from_str::<serde_json::Value>(t) {
            Ok(serde_json::Value::Array(_)) => FileKind::TableJson,
            Ok(serde_json::Value::Object(o)) => {
                let has = |k: &str| o.contains_key(k);
                if has("chi_table") {
                    FileKind::DesignResult
                } else if has("mission") && has("environment") {
                    FileKind::Case
                } else if has("c1_deg_per_ft") {
                    FileKind::Other("a fit-engine-out output".into())
                } else if has("spec") && has("recorded") {
                    FileKind::Other("a Monte Carlo summary".into())
                } else if has("load_limits") {
                    FileKind::Other("a mission data file".into())
                } else {
                    let keys: Vec<&str> = o.keys().take(6).map(String::as_str).collect();
                    FileKind::Other(format!("a JSON object with fields {}", keys.join(", ")))
                }
            }
            Ok(_) => FileKind::Other("a JSON value that is neither an object nor an array".into()),
            Err(e) => FileKind::Other(format!("JSON that does not parse ({e})")),
        }
    }

    /// The kind, as the errors say it.
    fn describe(&self) -> String {
        match self {
            FileKind::DesignResult => "a design result (result.json)".into(),
            FileKind::TableJson => "a Chi Table JSON".into(),
            FileKind::TableCsv => "a Chi Table CSV (chi_table.csv)".into(),
            FileKind::Case => "a case file (case.json)".into(),
            FileKind::Other(s) => s.clone(),
        }
    }

    fn is_table(&self) -> bool {
        matches!(
            self,
            FileKind::DesignResult | FileKind::TableJson | FileKind::TableCsv
        )
    }
}

/// What the file at `p` holds, or `None` when it cannot be read.
fn kind_of_file(p: &Path) -> Option<FileKind> {
    std::fs::read_to_string(p).ok().map(|t| FileKind::of(&t))
}

/// Refuse a `CASE TABLE` pair given the wrong way round (a table first, a
/// case second), saying the order; `command` is the command as typed.
pub fn check_case_then_table(command: &str, case: &Path, table: &Path) -> Result<()> {
    if let (Some(first), Some(FileKind::Case)) = (kind_of_file(case), kind_of_file(table)) {
        if first.is_table() {
            bail!(
                "the arguments are the wrong way round: `{command}` takes CASE.json first, then TABLE \
                 (got {} {} first and the case {} second); run `{command} {} {}`",
                first.describe(),
                case.display(),
                table.display(),
                table.display(),
                case.display()
            );
        }
    }
    Ok(())
}

/// A case file.
pub fn read_case(p: &Path) -> Result<Case> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    let kind = FileKind::of(&text);
    if kind != FileKind::Case && !matches!(kind, FileKind::Other(_)) {
        bail!(
            "{}: expected a case file (the case.json of `chango design`, or `chango case`'s output); got {}",
            p.display(),
            kind.describe()
        );
    }
    Case::from_json(&text).with_context(|| format!("case {}", p.display()))
}

/// A Chi Table: a design result JSON, a table JSON or a flight-table CSV.
pub fn read_table(p: &Path) -> Result<ChiTable> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    let expected =
        "expected a Chi Table: a design result (result.json), a table JSON or a chi_table.csv";
    let t = text.trim_start();
    if t.starts_with('{') || t.starts_with('[') {
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: {expected}; the JSON does not parse", p.display()))?;
        let t = match FileKind::of(&text) {
            FileKind::DesignResult => serde_json::from_value::<ChiTable>(v["chi_table"].clone())
                .with_context(|| format!("{}: the design result's chi_table", p.display()))?,
            FileKind::TableJson => serde_json::from_value::<ChiTable>(v)
                .with_context(|| format!("{}: the Chi Table JSON", p.display()))?,
            other => bail!("{}: {expected}; got {}", p.display(), other.describe()),
        };
        t.validate().with_context(|| p.display().to_string())?;
        Ok(t)
    } else {
        ChiTable::from_csv(&text).with_context(|| format!("{}: {expected}", p.display()))
    }
}

/// The error and its causes on one line, each sentence once. Engine errors
/// that wrap another as `#[error("{0}")]` or `#[error("prefix: {0}")]` (a
/// `#[from]` source) already hold their source's text, so anyhow's `{:#}`
/// printed it again for every level: `fly --engine-out-s 500` gave its
/// sentence three times. A cause whose text the line holds is left out.
fn error_message(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let m = cause.to_string();
        if line.contains(&m) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&m);
    }
    line
}

/// The first line of `chango --help`, and what a Chi Table is.
const ABOUT: &str = "Day-of-launch Chi Table design for the SLS boost stage.
A Chi Table is the roll, pitch, yaw and throttle the boost stage flies open-loop, \
against altitude gained since liftoff, from liftoff to booster separation.";

// Each subcommand's help ends with examples that run as written after the
// README's quick start (`chango design --month 1 -o out`); the unit tests
// below parse every one of them.
const EXAMPLES: &str = "Examples:
  chango design --month 1 -o out
  chango fly out/case.json out/result.json --engine-out-s 60";

const SIMULATE_EXAMPLES: &str = "Examples:
  chango simulate --month 3
  chango simulate out/case.json --azimuth 87.6 --pitch-rate 0.47 --json";

const DESIGN_EXAMPLES: &str = "Examples:
  chango design --month 1 -o out
  chango design --month 5 --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt -o tampa";

const CASE_EXAMPLES: &str = "Examples:
  chango case --month 7 --pmbt 80
  chango case --month 5 --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt > case.json";

const FLY_EXAMPLES: &str = "Examples:
  chango fly out/case.json out/chi_table.csv
  chango fly out/case.json out/result.json --slip-min 30 --engine-out-s 60";

const PROTECT_EXAMPLES: &str = "Examples:
  chango design --sounding data/soundings/iem_raob_KTBW_1999050400Z.txt --month 5 -o may
  chango protect may/case.json may/result.json --hours 4 --plot protect.svg";

const ADJUST_EXAMPLES: &str = "Examples:
  chango adjust out/result.json --slip-min 30 --case out/case.json --csv
  chango adjust out/result.json --engine-out-s 60 --case out/case.json";

const FIT_ENGINE_OUT_EXAMPLES: &str = "Examples:
  chango fit-engine-out --month 1 --times 30,60,90
  chango fit-engine-out --month 1 --json > fit.json";

const PLOT_EXAMPLES: &str = "Examples:
  chango plot table out/result.json -o table.svg
  chango plot winds out/case.json -o winds.svg";

const MONTECARLO_EXAMPLES: &str = "Examples:
  chango montecarlo --cases 50 --seed 7 --month 1 --solver newton -o mc
  chango montecarlo --set mc --case 12 -o one";

const BACKUP_EXAMPLES: &str = "Examples:
  chango backup /var/backups/chango/chango-today.db
  chango backup chango.dump --database-url postgres://chango@db/chango";

const VERIFY_EXAMPLES: &str = "Examples:
  chango verify --database-url /var/backups/chango/chango-today.db
  chango verify --database-url postgres://chango@db/chango";

const SERVE_EXAMPLES: &str = "Examples:
  chango serve
  chango serve --config deploy/chango.toml --check";

#[derive(Parser)]
#[command(name = "chango", version, about = ABOUT, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one simulation at a design point and print events and separation state.
    #[command(after_help = SIMULATE_EXAMPLES)]
    Simulate(simulate::SimulateArgs),
    /// Design a Chi Table; writes result.json, chi_table.csv and case.json.
    #[command(after_help = DESIGN_EXAMPLES)]
    Design(design::DesignArgs),
    /// Print the complete case file that `design` with the same flags runs.
    #[command(after_help = CASE_EXAMPLES)]
    Case {
        #[command(flatten)]
        source: CaseSource,
    },
    /// Fly a Chi Table (result.json or CSV) under a case's environment,
    /// optionally slip-adjusted and with an engine out (the engine-out
    /// flight of docs/MODEL.md §9: the table up to t_eo, the modified table after).
    #[command(after_help = FLY_EXAMPLES)]
    Fly(fly::FlyArgs),
    /// Apply the launch-slip yaw bias and/or engine-out I-Loads to a table
    /// (the table as the flight software holds it after the engine out).
    #[command(after_help = ADJUST_EXAMPLES)]
    Adjust(fly::AdjustArgs),
    /// Design, then fit the engine-out pitch coefficients (c1, c2) over
    /// engine-out cases, each flown as the engine-out flight.
    #[command(after_help = FIT_ENGINE_OUT_EXAMPLES)]
    FitEngineOut(fly::FitEngineOutArgs),
    /// Write SVG plots: a Chi Table, an assessment, the design space, the winds.
    #[command(after_help = PLOT_EXAMPLES)]
    Plot {
        #[command(subcommand)]
        plot: plot::PlotCommand,
    },
    /// Run a Monte Carlo set on the reference mission: dispersed designs, each
    /// table flown on a later wind; writes cases.jsonl, summary.json and plots.
    #[command(after_help = MONTECARLO_EXAMPLES)]
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Fly a Chi Table on wind changes drawn from a balloon until launch: the statistical load check (docs/MODEL.md §10).
    #[command(after_help = PROTECT_EXAMPLES)]
    Protect(protect::ProtectArgs),
    /// Run the HTTP service (defaults: 127.0.0.1:8080, ./chango.db, the reference mission).
    #[command(after_help = SERVE_EXAMPLES)]
    Serve(serve::ServeArgs),
    /// Back up the service's database while it runs: SQLite by VACUUM INTO
    /// (through the running service, which holds the file), PostgreSQL by
    /// pg_dump; PATH is written whole or not at all.
    #[command(after_help = BACKUP_EXAMPLES)]
    Backup(ops::BackupArgs),
    /// Re-hash every stored version, fit, assessment and statistical check
    /// against its stored SHA-256 and check the selection log's hash chain;
    /// exit 1 naming the first mismatch.
    #[command(after_help = VERIFY_EXAMPLES)]
    Verify(ops::VerifyArgs),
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
        Command::Backup(args) => ops::run_backup(args),
        Command::Verify(args) => ops::run_verify(args),
    }
}

/// The `chango` command line: parse the arguments, run the command, and
/// exit with 2 on an error (74 on an I/O error; 1 when `verify` finds a
/// mismatch), the message on stderr.
pub fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        if let Some(m) = e.downcast_ref::<ops::VerifyFailed>() {
            eprintln!("{m}");
            std::process::exit(1);
        }
        eprintln!("error: {}", error_message(&e));
        std::process::exit(match e.downcast_ref::<std::io::Error>() {
            Some(_) => 74,
            None => 2,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every command of the tree under `cmd`, with its path from `chango`
    /// (clap's generated `help` subcommands left out).
    fn commands(cmd: &clap::Command, path: &str, out: &mut Vec<(String, clap::Command)>) {
        out.push((path.to_string(), cmd.clone()));
        for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
            commands(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    fn all_commands() -> Vec<(String, clap::Command)> {
        let mut root = Cli::command();
        root.build();
        let mut out = Vec::new();
        commands(&root, "chango", &mut out);
        out
    }

    /// No help text, short (-h) or long (--help), of any command shows a
    /// backslash: clap prints doc comments verbatim, so rustdoc's `\[s\]`
    /// escapes came out as `\[s\]`.
    #[test]
    fn no_help_has_a_backslash() {
        let all = all_commands();
        assert!(all.len() >= 14, "{} commands", all.len());
        for (path, mut cmd) in all {
            for help in [
                cmd.render_help().to_string(),
                cmd.render_long_help().to_string(),
            ] {
                if let Some(line) = help.lines().find(|l| l.contains('\\')) {
                    panic!("`{path} --help` shows a backslash: {line:?}");
                }
            }
        }
    }

    /// Every command's help ends with an "Examples:" block of one or two
    /// lines, one at least of the command itself, each a `chango` command
    /// line the parser accepts (a shell redirect after ` > ` is left to the
    /// shell).
    #[test]
    fn every_command_ends_with_examples_that_parse() {
        for (path, mut cmd) in all_commands() {
            let help = cmd.render_long_help().to_string();
            let (_, examples) = help
                .rsplit_once("\nExamples:\n")
                .unwrap_or_else(|| panic!("`{path} --help` has no examples:\n{help}"));
            let lines: Vec<&str> = examples.lines().filter(|l| !l.trim().is_empty()).collect();
            assert!(
                (1..=2).contains(&lines.len()),
                "`{path}`: {} example lines",
                lines.len()
            );
            assert!(
                lines
                    .iter()
                    .any(|l| l.trim().starts_with(&format!("{path} "))),
                "`{path}` has no example of its own: {lines:?}"
            );
            for line in lines {
                let command = line.trim().split(" > ").next().unwrap();
                let words: Vec<&str> = command.split_whitespace().collect();
                if let Err(e) = Cli::try_parse_from(&words) {
                    panic!("`{path}`'s example {line:?} does not parse: {e}");
                }
            }
        }
    }

    /// `chango --help` says, in one line, what a Chi Table is.
    #[test]
    fn top_help_says_what_a_chi_table_is() {
        let help = Cli::command().render_help().to_string();
        assert!(
            help.lines().any(
                |l| l.starts_with("A Chi Table is the roll, pitch, yaw and throttle")
                    && l.contains("liftoff to booster separation")
            ),
            "{help}"
        );
    }

    /// A number after a flag that takes one, negative or not, is its value.
    #[test]
    fn negative_numbers_are_values() {
        for (args, flag) in [
            (&["chango", "case", "--pmbt", "-200"][..], "pmbt"),
            (
                &[
                    "chango",
                    "simulate",
                    "--azimuth",
                    "-5",
                    "--pitch-rate",
                    "-0.5",
                ],
                "azimuth",
            ),
            (
                &[
                    "chango",
                    "fly",
                    "c",
                    "t",
                    "--slip-min",
                    "-30",
                    "--engine-out-s",
                    "-1",
                ],
                "slip",
            ),
            (&["chango", "adjust", "t", "--slip-min", "-30"], "slip"),
            (&["chango", "fit-engine-out", "--times", "-10,20"], "times"),
            (
                &["chango", "plot", "winds", "c", "--top-km", "-3"],
                "top-km",
            ),
        ] {
            if let Err(e) = Cli::try_parse_from(args) {
                panic!("{flag}: {args:?}: {e}");
            }
        }
    }

    /// `--set` takes the whole set from its summary: a set flag beside it
    /// is refused, and it needs `--case`.
    #[test]
    fn montecarlo_set_stands_alone() {
        let ok = ["chango", "montecarlo", "--set", "mc", "--case", "3"];
        assert!(Cli::try_parse_from(ok).is_ok());
        for extra in [["--solver", "powell"], ["--seed", "7"], ["--cases", "50"]] {
            let args: Vec<&str> = ok.iter().copied().chain(extra).collect();
            assert!(Cli::try_parse_from(&args).is_err(), "{args:?}");
        }
        assert!(Cli::try_parse_from(["chango", "montecarlo", "--set", "mc"]).is_err());
    }

    #[derive(Debug, thiserror::Error)]
    #[error("engine_out_s: must be in the flight")]
    struct Leaf;

    #[derive(Debug, thiserror::Error)]
    #[error("case error: {0}")]
    struct Middle(#[from] Leaf);

    #[derive(Debug, thiserror::Error)]
    #[error("{0}")]
    struct Outer(#[from] Middle);

    /// The engine's `#[error("{0}")]` wrappers print each sentence once,
    /// and a context keeps its own words in front.
    #[test]
    fn error_message_says_each_sentence_once() {
        let e = anyhow::Error::from(Outer(Middle(Leaf)));
        assert_eq!(
            format!("{e:#}"),
            "case error: engine_out_s: must be in the flight: case error: engine_out_s: must be in the flight: engine_out_s: must be in the flight"
        );
        assert_eq!(
            error_message(&e),
            "case error: engine_out_s: must be in the flight"
        );
        let e = e.context("case out/case.json");
        assert_eq!(
            error_message(&e),
            "case out/case.json: case error: engine_out_s: must be in the flight"
        );
    }

    #[test]
    fn file_kinds_are_told_from_content() {
        assert_eq!(FileKind::of(r#"{"chi_table": []}"#), FileKind::DesignResult);
        assert_eq!(FileKind::of("[]"), FileKind::TableJson);
        assert_eq!(
            FileKind::of(&format!(
                "{}\n0,0,90,0,100\n",
                crate::engine::flight::chi_table::CSV_HEADER
            )),
            FileKind::TableCsv
        );
        assert_eq!(
            FileKind::of(r#"{"mission": {}, "environment": {}}"#),
            FileKind::Case
        );
        assert_eq!(
            FileKind::of(r#"{"a": 1, "b": 2}"#),
            FileKind::Other("a JSON object with fields a, b".into())
        );
    }
}
