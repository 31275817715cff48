//! `chango montecarlo`: a Monte Carlo set on the reference mission, with a
//! progress line, its cases, summary and plots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::engine::design::SolverKind;
use crate::engine::montecarlo::{self, Dispersions, MonteCarlo, SetSpec, Summary};
use crate::engine::reference::MissionData;
use crate::plot;

// The flags of `chango montecarlo` (its help text is on the subcommand).
#[derive(Args)]
pub struct MonteCarloArgs {
    /// Number of cases.
    #[arg(long, default_value_t = 2000, allow_negative_numbers = true)]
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
    /// Run (and print) only this case of the set; with --write-case, also
    /// write its two case files.
    #[arg(long = "case")]
    case_index: Option<u32>,
    /// With --case: the set is the one a run wrote into this directory (or
    /// this summary.json): its cases, seed, month, solver and dispersions,
    /// in place of those flags; the re-run is checked against the set's
    /// cases.jsonl when it is there.
    #[arg(
        long = "set",
        requires = "case_index",
        conflicts_with_all = ["cases", "seed", "month", "solver", "dispersions"]
    )]
    set: Option<PathBuf>,
    /// With --case: also write design_case.json and flight_case.json to the
    /// output directory.
    #[arg(long = "write-case", requires = "case_index")]
    write_case: bool,
    /// Output directory.
    #[arg(short = 'o', long = "out", default_value = "montecarlo")]
    out: PathBuf,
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

/// The set a run wrote into `path` (a directory or its summary.json): the
/// `spec` of its summary, and the directory.
fn read_set(path: &Path) -> Result<(SetSpec, PathBuf)> {
    let (summary, dir) = if path.is_dir() {
        (path.join("summary.json"), path.to_path_buf())
    } else {
        let dir = path.parent().map_or_else(PathBuf::new, Path::to_path_buf);
        (path.to_path_buf(), dir)
    };
    let text = std::fs::read_to_string(&summary).with_context(|| {
        format!(
            "--set {}: reading {} (a set's directory holds the summary.json its run wrote)",
            path.display(),
            summary.display()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("--set: {} is not JSON", summary.display()))?;
    let spec = v.get("spec").cloned().with_context(|| {
        format!(
            "--set: {} has no spec; expected a Monte Carlo summary.json",
            summary.display()
        )
    })?;
    let spec: SetSpec = serde_json::from_value(spec)
        .with_context(|| format!("--set: the spec of {}", summary.display()))?;
    Ok((spec, dir))
}

/// Compare a re-run case's outcome with its line in the set's cases.jsonl
/// (when the set's directory holds one), on stderr.
fn check_against_set(dir: &Path, index: u32, outcome: &serde_json::Value) -> Result<()> {
    let path = dir.join("cases.jsonl");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let line = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v.get("index").and_then(serde_json::Value::as_u64) == Some(u64::from(index)));
    match line {
        Some(l) if &l == outcome => {
            eprintln!("case {index}: the same outcome as in {}", path.display());
        }
        Some(_) => bail!(
            "case {index}: the re-run's outcome differs from {}'s line (the set was run by another build or spec)",
            path.display()
        ),
        None => eprintln!("case {index}: not in {}", path.display()),
    }
    Ok(())
}

/// The set the flags name.
fn set_spec(args: &MonteCarloArgs) -> Result<SetSpec> {
    let dispersions = match &args.dispersions {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            crate::engine::models::case::parse_json::<Dispersions>(&text)
                .with_context(|| format!("dispersions file {}", p.display()))?
        }
        None => Dispersions::default(),
    };
    Ok(SetSpec {
        cases: args.cases,
        seed: args.seed,
        month: args.month,
        solver: args.solver,
        dispersions,
    })
}

/// Run the set (or one case of it) and write its outputs.
pub fn run(args: MonteCarloArgs) -> Result<()> {
    if let Some(i) = args.case_index {
        return run_one(&args, i);
    }
    let spec = set_spec(&args)?;
    let t_prep = Instant::now();
    let mc = MonteCarlo::prepare(&MissionData::reference(), spec.clone())?;
    let prep_s = t_prep.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out)?;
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
        "wrote {}",
        super::design::output_paths(
            &args.out,
            &[
                "cases.jsonl",
                "summary.json",
                "iterations.svg",
                "separation_errors.svg",
                "alpha_peaks.svg"
            ]
        )
    );
    Ok(())
}

/// Re-run case `i` of the set (the flags' or `--set`'s) and print its
/// outcome; with --write-case, also write its two case files.
fn run_one(args: &MonteCarloArgs, i: u32) -> Result<()> {
    let (spec, set_dir) = match &args.set {
        Some(p) => {
            let (spec, dir) = read_set(p)?;
            (spec, Some(dir))
        }
        None => {
            let spec = set_spec(args)?;
            // A set's own directory given as -o with flags that name
            // another set (e.g. no --solver for a Newton set): that case
            // would not be the set's.
            if let Ok((theirs, _)) = read_set(&args.out) {
                if theirs != spec {
                    bail!(
                        "{} holds a set of {} cases, seed {}, month {}, solver {}, which the flags do not name: \
                         pass --set {} to re-run its case {i}, or -o another directory",
                        args.out.display(),
                        theirs.cases,
                        theirs.seed,
                        theirs.month,
                        theirs.solver.as_str(),
                        args.out.display()
                    );
                }
            }
            (spec, None)
        }
    };
    if i >= spec.cases {
        bail!("--case {i}: must be below the set's cases ({})", spec.cases);
    }
    eprintln!(
        "case {i} of the set of {} cases, seed {}, month {}, solver {}{}",
        spec.cases,
        spec.seed,
        spec.month,
        spec.solver.as_str(),
        match &args.set {
            Some(p) => format!(" (from --set {})", p.display()),
            None => " (from the flags; --set DIR takes a run's own)".to_string(),
        }
    );
    let mc = MonteCarlo::prepare(&MissionData::reference(), spec.clone())?;
    let t0 = Instant::now();
    let outcome = mc.run_case(i);
    let wall_s = t0.elapsed().as_secs_f64();
    println!("{}", serde_json::to_string_pretty(&outcome)?);
    println!("wall time: {wall_s:.3} s");
    if let Some(dir) = &set_dir {
        check_against_set(dir, i, &serde_json::to_value(&outcome)?)?;
    }
    if args.write_case {
        let (design_case, flight_case, _) = mc.cases_of(i);
        std::fs::create_dir_all(&args.out)?;
        std::fs::write(
            args.out.join("design_case.json"),
            design_case.to_json_pretty(),
        )?;
        std::fs::write(
            args.out.join("flight_case.json"),
            flight_case.to_json_pretty(),
        )?;
        println!(
            "wrote {} (case {i} of seed {})",
            super::design::output_paths(&args.out, &["design_case.json", "flight_case.json"]),
            spec.seed
        );
    }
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
