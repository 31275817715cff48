//! Appending a selection to a launch's audit log, whichever way it comes
//! (the JSON route or the board's form), and starting the fly-back of the
//! selected table on the launch's earlier balloons.
//!
//! **The guard (issue 24).** A table that is not GO on the launch's newest
//! balloon — NO-GO there, not judged, or not checked on it at all
//! ([`crate::service::work::checks::standing`]) — is refused with 409
//! `selection_not_go` naming the version, the balloon and the failed
//! indicators (`"failed": […]`), and nothing is stored, unless the caller
//! confirms with `confirm = "no-go"` and a non-empty note; the log entry
//! then keeps what it was confirmed over (`over_no_go`).

use tracing::Instrument;

use super::{require_launch, AppState};
use crate::service::base::time::now_rfc3339;
use crate::service::domain::error::AppError;
use crate::service::domain::ids::check_id;
use crate::service::http::auth::Caller;
use crate::service::store::{NewSelection, SelectionRecord, VersionSelector};
use crate::service::work::checks::{standing, Standing};

/// The word that confirms a selection over a table not GO on the newest
/// balloon.
pub const CONFIRM_NO_GO: &str = "no-go";

/// Longest note kept with a selection [characters].
pub const MAX_NOTE_CHARS: usize = 2000;

/// Check a selection's fields and the guard, and append it: the stored
/// entry, or the error naming the field, or the 409 of a table not GO on
/// the newest balloon (nothing stored). `confirm` is the request's
/// `confirm` (only [`CONFIRM_NO_GO`] is accepted, and with a note).
pub async fn append_selection(
    st: &AppState,
    launch: &str,
    caller: &Caller,
    version: i64,
    note: &str,
    confirm: Option<&str>,
) -> Result<SelectionRecord, AppError> {
    check_id("launch", launch)?;
    if version < 1 {
        return Err(AppError::invalid(
            "version",
            format!("must be a version number from 1 (got {version})"),
        ));
    }
    if note.chars().count() > MAX_NOTE_CHARS {
        return Err(AppError::invalid(
            "note",
            format!("must be at most {MAX_NOTE_CHARS} characters"),
        ));
    }
    if note
        .chars()
        .any(|c| c.is_control() && c != '\n' && c != '\t')
    {
        return Err(AppError::invalid(
            "note",
            "must not contain control characters other than newline and tab",
        ));
    }
    let confirmed = match confirm {
        None => false,
        Some(CONFIRM_NO_GO) => {
            if note.trim().is_empty() {
                return Err(AppError::invalid(
                    "note",
                    "a selection confirmed over a NO-GO needs a note saying why",
                ));
            }
            true
        }
        Some(other) => {
            return Err(AppError::invalid(
                "confirm",
                format!("must be {CONFIRM_NO_GO:?} when given (got {other:?})"),
            ))
        }
    };
    require_launch(st, launch).await?;
    let Some(v) = st
        .store
        .get_version(launch, VersionSelector::Number(version))
        .await?
    else {
        return Err(AppError::invalid(
            "version",
            format!("launch {launch:?} has no chi table version {version}"),
        ));
    };
    let over_no_go = match standing(&*st.store, &v).await? {
        Standing::NoBalloon | Standing::Go { .. } => None,
        Standing::NotGo {
            balloon_id,
            failed,
            reason,
        } => {
            if !confirmed {
                return Err(AppError::new(
                    axum::http::StatusCode::CONFLICT,
                    "selection_not_go",
                    format!(
                        "{reason}; to select it anyway send \"confirm\": \"{CONFIRM_NO_GO}\" with a note saying why"
                    ),
                )
                .with_failed(failed));
            }
            tracing::warn!(
                launch,
                version,
                balloon = %balloon_id,
                ?failed,
                "a selection confirmed over a table not GO on the newest balloon"
            );
            Some(
                serde_json::json!({
                    "balloon_id": balloon_id,
                    "failed": failed,
                    "reason": reason,
                })
                .to_string(),
            )
        }
    };
    let stored = st
        .store
        .select_version(NewSelection {
            launch: launch.to_string(),
            version,
            note: note.to_string(),
            selected_by: caller.label.clone(),
            role: caller.role.name().to_string(),
            created_at: now_rfc3339(),
            over_no_go,
        })
        .await?;
    let Some(s) = stored else {
        return Err(AppError::invalid(
            "version",
            format!("launch {launch:?} has no chi table version {version}"),
        ));
    };
    tracing::info!(
        launch,
        version = s.version,
        seq = s.seq,
        sha256 = %s.chi_table_sha256,
        by = %s.selected_by,
        "chi table selected"
    );
    // The newly selected table's statistical checks follow its
    // deterministic ones, on an idle worker.
    st.pool.protect_launch(launch);
    // Every earlier balloon gets a verdict on the selected table.
    let (st2, l2, seq, version) = (st.clone(), launch.to_string(), s.seq, s.version);
    let span = tracing::info_span!("selection_checks", launch = %l2, version, seq);
    tokio::spawn(
        async move {
            let deps = crate::service::work::checks::CheckDeps {
                store: &*st2.store,
                missions: &st2.missions,
                cpu: &st2.cpu,
            };
            match crate::service::work::checks::check_earlier_balloons(&deps, &l2, version, seq).await {
                Ok(n) => tracing::info!(stored = n, "earlier balloons checked against the selection"),
                Err(e) => tracing::warn!(error = %e, "earlier balloons not all checked against the selection"),
            }
            // Their statistical checks may follow now.
            st2.pool.protect_launch(&l2);
        }
        .instrument(span),
    );
    Ok(s)
}
