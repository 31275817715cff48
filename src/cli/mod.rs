//! The `chango` command line, one file per command family; `main.rs`
//! parses and dispatches. The helpers here are shared by the families.

pub mod design;
pub mod fly;
pub mod montecarlo;
pub mod plot;
pub mod serve;
pub mod simulate;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

use chango::engine::environment;
use chango::engine::flight::chi_table::ChiTable;
use chango::engine::models::case::Case;
use chango::engine::reference::MissionData;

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
) -> Result<chango::engine::models::case::EnvironmentCase> {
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
