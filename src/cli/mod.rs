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
    /// Case file (MODEL.md §12). Without it: the embedded reference mission.
    case: Option<PathBuf>,
    /// Month (1-12) of the reference mission's mean environment.
    #[arg(long, default_value_t = 1)]
    month: u8,
    /// PMBT \[deg F\] (default: the case's, or the reference month's).
    #[arg(long)]
    pmbt: Option<f64>,
    /// A balloon sounding prepared onto the reference mission's month
    /// (MODEL.md §11), its format told from its content: JSON levels, IEM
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
