//! `chango protect`: the statistical load check of a Chi Table on a
//! balloon's case (docs/MODEL.md §10, chango's choices: the statistical
//! load check), beside the deterministic check on the balloon as measured,
//! and the board's verdict that needs both.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::engine::flight::verdict::{LoadLimits, Verdict};
use crate::engine::models::case::Case;
use crate::engine::montecarlo::protection::{
    combined_verdict, protect, ProtectionResult, ProtectionSpec, DEFAULT_DRAWS, DEFAULT_PERCENTILE,
};
use crate::engine::reference::MissionData;
use crate::plot;

use super::{read_case, read_table};

// The flags of `chango protect` (its help text is on the subcommand).
#[derive(Args)]
pub struct ProtectArgs {
    /// The balloon's case file (its prepared environment is the measured
    /// wind W_b), e.g. the case.json `chango design` writes.
    case: PathBuf,
    /// Table: a design result JSON or a flight-table CSV.
    table: PathBuf,
    /// Time from the balloon's release to the planned launch [h]: rho_t =
    /// exp(-hours / 60 h).
    #[arg(long)]
    hours: f64,
    /// Number of wind changes drawn.
    #[arg(long, default_value_t = DEFAULT_DRAWS)]
    draws: u32,
    /// Seed: draw i depends on (seed, i) alone.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The percentile of each indicator's peak that must be within its
    /// limit (99.865: one-sided 3 sigma).
    #[arg(long, default_value_t = DEFAULT_PERCENTILE)]
    percentile: f64,
    /// Month (1-12) of the RRA wind statistics (default: the month the
    /// case's environment was prepared for, from its provenance).
    #[arg(long)]
    month: Option<u8>,
    /// Judge against this mission data file's `load_limits` (default: the
    /// embedded reference mission's).
    #[arg(long = "limits-from")]
    limits_from: Option<PathBuf>,
    /// Threads (default: available cores; the result does not depend on it).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the plot of the peaks' distributions (SVG) here.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print the result as JSON (every draw's peaks included).
    #[arg(long)]
    json: bool,
}

/// The `load_limits` of a mission data file, or the reference mission's.
pub fn load_limits(path: Option<&Path>) -> Result<LoadLimits> {
    Ok(match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let data: MissionData = crate::engine::models::case::parse_json(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            data.check()
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            data.load_limits
        }
        None => MissionData::reference().load_limits,
    })
}

/// The month a case's environment was prepared for (its provenance's
/// `month`), when it says.
fn provenance_month(case: &Case) -> Option<u8> {
    case.environment
        .provenance
        .as_ref()?
        .get("month")?
        .as_u64()
        .and_then(|m| u8::try_from(m).ok())
}

fn word(v: Verdict) -> &'static str {
    match v {
        Verdict::Go => "GO",
        Verdict::NoGo => "NO-GO",
    }
}

fn opt(v: Option<f64>, scale: f64, decimals: usize) -> String {
    v.map_or_else(
        || "n/a (a draw without a peak)".to_string(),
        |x| format!("{:.decimals$}", x / scale),
    )
}

fn print_text(r: &ProtectionResult, wall_s: f64, threads: usize) {
    let s = &r.spec;
    println!(
        "statistical load check: {} draws, seed {}, {} h from the balloon's release to launch \
         (rho_t = exp(-{} / {} h) = {:.6}), month {} RRA statistics, change scale {} m",
        s.draws,
        s.seed,
        s.hours,
        s.hours,
        s.decorrelation_time_h,
        r.rho_t,
        s.month,
        s.correlation_length_m
    );
    if let Some(w) = &r.wind_change_rms_m_s {
        println!(
            "wind change drawn (r.m.s. 0-50 km): p50 {:.2} m/s, p99 {:.2} m/s, max {:.2} m/s",
            w.p50, w.p99, w.max
        );
    }
    for i in &r.indicators {
        let (unit, scale, d) = match i.indicator.as_str() {
            "alpha_total_deg" => ("deg", 1.0, 3),
            _ => ("kPa·deg", 1000.0, 2),
        };
        let balloon = r
            .balloon_verdict
            .as_ref()
            .and_then(|v| v.indicators.iter().find(|b| b.indicator == i.indicator))
            .and_then(|b| b.peak)
            .map(|p| p.value);
        println!(
            "  {:<22} limit {} {unit}: balloon {}, p50 {}, p99 {}, p99.865 {}; over the limit {} of {} ({:.3} %){}",
            i.indicator,
            opt(Some(i.limit), scale, d),
            opt(balloon, scale, d),
            opt(i.p50, scale, d),
            opt(i.p99, scale, d),
            opt(i.p99_865, scale, d),
            i.over_limit,
            i.peaks.len(),
            100.0 * i.fraction_over_limit,
            if i.within_limit { "" } else { "  FAILED" }
        );
        if (s.percentile - 99.865).abs() > 1e-12 {
            println!(
                "  {:<22} p{} {}",
                "",
                s.percentile,
                opt(i.at_percentile, scale, d)
            );
        }
    }
    if !r.failures.is_empty() {
        println!(
            "{} draws without a flight (counted over every limit), first: draw {}: {}",
            r.failures.len(),
            r.failures[0].index,
            r.failures[0].reason
        );
    }
    match (&r.balloon_verdict, &r.balloon_error) {
        (Some(v), _) => println!(
            "deterministic verdict (the balloon as measured): {}{}",
            word(v.verdict),
            if v.failed.is_empty() {
                String::new()
            } else {
                format!(" (failed: {})", v.failed.join(", "))
            }
        ),
        (None, e) => println!(
            "deterministic verdict (the balloon as measured): NO-GO (the flight failed: {})",
            e.as_deref().unwrap_or("unknown")
        ),
    }
    println!(
        "statistical verdict (p{} of each peak within its limit): {}{}",
        s.percentile,
        word(r.verdict),
        if r.failed.is_empty() {
            String::new()
        } else {
            format!(" (failed: {})", r.failed.join(", "))
        }
    );
    let board = r
        .balloon_verdict
        .as_ref()
        .map_or(Verdict::NoGo, |d| combined_verdict(d, r));
    println!("verdict (both must pass): {}", word(board));
    println!("wall time {wall_s:.2} s on {threads} threads");
}

/// Run the check and print it.
pub fn run(args: ProtectArgs) -> Result<()> {
    let case = read_case(&args.case)?;
    let table = read_table(&args.table)?;
    let limits = load_limits(args.limits_from.as_deref())?;
    let month = match (args.month, provenance_month(&case)) {
        (Some(m), _) | (None, Some(m)) => m,
        (None, None) => bail!(
            "--month: the case's environment does not say which month it was prepared for; give --month 1..12"
        ),
    };
    let spec = ProtectionSpec {
        percentile: args.percentile,
        ..ProtectionSpec::new(args.draws, args.seed, month, args.hours)
    };
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let t0 = Instant::now();
    let result = protect(&table, &case, &limits, &spec, threads, |_| {
        ControlFlow::Continue(())
    })?;
    let wall_s = t0.elapsed().as_secs_f64();
    if let Some(p) = &args.plot {
        let svg = plot::protection::protection_svg(
            &format!("Statistical load check: {} h to launch", result.spec.hours),
            &result,
        );
        std::fs::write(p, svg).with_context(|| format!("writing {}", p.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print_text(&result, wall_s, threads);
    }
    Ok(())
}
