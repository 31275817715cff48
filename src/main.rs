//! `chango` command line: the offline design tools and the service. Each
//! command family lives in [`cli`]; this file parses and dispatches.

mod cli;

use anyhow::Result;
use clap::{Parser, Subcommand};

use cli::CaseSource;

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
    Simulate(cli::simulate::SimulateArgs),
    /// Design a Chi Table; writes result.json and chi_table.csv.
    Design(cli::design::DesignArgs),
    /// Print the complete case file that `design` with the same flags runs.
    Case {
        #[command(flatten)]
        source: CaseSource,
    },
    /// Fly a Chi Table (result.json or CSV) under a case's environment,
    /// optionally slip-adjusted and with an engine out (the engine-out
    /// flight of docs/MODEL.md §9: the table up to t_eo, the modified table after).
    Fly(cli::fly::FlyArgs),
    /// Apply the launch-slip yaw bias and/or engine-out I-Loads to a table
    /// (the table as the flight software holds it after the engine out).
    Adjust(cli::fly::AdjustArgs),
    /// Design, then fit the engine-out pitch coefficients (c1, c2) over
    /// engine-out cases, each flown as the engine-out flight.
    FitEngineOut(cli::fly::FitEngineOutArgs),
    /// Write SVG plots: a Chi Table, an assessment, the design space, the winds.
    Plot {
        #[command(subcommand)]
        plot: cli::plot::PlotCommand,
    },
    /// Run a Monte Carlo set on the reference mission: dispersed designs, each
    /// table flown on a later wind; writes cases.jsonl, summary.json and plots.
    Montecarlo(cli::montecarlo::MonteCarloArgs),
    /// Run the HTTP service (defaults: 127.0.0.1:8080, ./chango.db, the reference mission).
    Serve(cli::serve::ServeArgs),
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(args) => cli::simulate::run(args),
        Command::Design(args) => cli::design::run(args),
        Command::Case { source } => cli::design::run_case(source),
        Command::Fly(args) => cli::fly::run_fly(args),
        Command::Adjust(args) => cli::fly::run_adjust(args),
        Command::FitEngineOut(args) => cli::fly::run_fit_engine_out(args),
        Command::Plot { plot } => cli::plot::run(plot),
        Command::Montecarlo(args) => cli::montecarlo::run(args),
        Command::Serve(args) => cli::serve::run(args),
    }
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
