//! The Chi Table figure of a stored version (optionally over another), as
//! SVG: served by the plot route and embedded in the ops page.

use super::versions::{load_version, table_and_case};
use super::AppState;
use crate::plot::{self, LabelledTable};
use crate::service::domain::error::AppError;
use crate::service::store::VersionRecord;
use crate::service::work::cpu::run_cpu;

pub fn version_label(v: &VersionRecord) -> String {
    format!("v{} ({})", v.head.version, v.head.balloon_id)
}

/// The Chi Table plot of a version, optionally over another one.
pub async fn table_svg(
    st: &AppState,
    launch: &str,
    version: &str,
    compare: Option<&str>,
) -> Result<String, AppError> {
    let v = load_version(st, launch, version).await?;
    let (table, _) = table_and_case(st, &v).await?;
    let other = match compare {
        Some(c) => {
            let o = load_version(st, launch, c)
                .await
                .map_err(|e| e.with_field("compare"))?;
            let (t, _) = table_and_case(st, &o).await?;
            Some((version_label(&o), o.head.sha256, t))
        }
        None => None,
    };
    let title = match &other {
        Some((l, _, _)) => format!("Chi Table: {launch} {} over {l}", version_label(&v)),
        None => format!("Chi Table: {launch} {}", version_label(&v)),
    };
    let provenance = serde_json::from_str::<serde_json::Value>(&v.provenance).ok();
    let about = plot::provenance_about(provenance.as_ref(), Some(&v.head.balloon_id));
    let main_label = version_label(&v);
    let main_sha = v.head.sha256.clone();
    run_cpu(&st.cpu, move || {
        let main = LabelledTable {
            label: main_label,
            sha256: main_sha,
            table: &table,
        };
        let cmp = other.as_ref().map(|(l, s, t)| LabelledTable {
            label: l.clone(),
            sha256: s.clone(),
            table: t,
        });
        plot::chi_table_svg(&title, &about, &main, cmp.as_ref())
    })
    .await
}
