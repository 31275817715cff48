//! The launches with their verdict now: the overview at the top of the
//! operations page, from each launch's board data.

use maud::{html, Markup};

use super::badge;
use crate::service::http::api::board_data::{BoardData, NowKind};

/// The warnings of the launch's balloons: how many on the newest, how
/// many in all (each balloon's are on its board row).
fn warnings_count(d: &BoardData) -> Markup {
    let newest = d.rows.last().map_or(0, |r| r.warnings.len());
    let all: usize = d.rows.iter().map(|r| r.warnings.len()).sum();
    html! {
        td class="warnings-count" data-newest=(newest) data-all=(all) {
            @if all == 0 { "none" } @else {
                b { (newest) } " on the newest balloon"
                @if all > newest { ", " (all) " in all" }
            }
        }
    }
}

/// The overview table of `boards` (one per launch, in listing order).
pub fn overview(boards: &[BoardData]) -> Markup {
    html! {
        section id="boards" {
            h2 { "Launch-day boards" }
            table {
                tr { th { "launch" } th { "verdict now" } th { "selected table" } th { "newest balloon" } th { "warnings" } }
                @if boards.is_empty() {
                    tr { td colspan="5" { "no launches yet" } }
                }
                @for d in boards {
                    tr class="launch" data-launch=(d.launch) {
                        td { a href={ "/launches/" (d.launch) } { (d.launch) } }
                        td {
                            @match (d.now.kind, &d.now.cell) {
                                (NowKind::Checked, Some(c)) => { (badge(&c.verdict)) }
                                (NowKind::Pending, _) => { span class="badge none" data-verdict="pending" { "PENDING" } }
                                (NowKind::NoTableSelected, c) => {
                                    span class="badge none" data-verdict="none" { "NO TABLE SELECTED" }
                                    @if let Some(c) = c {
                                        br; span class="muted" { "latest v" (c.version) " would give " (c.verdict) }
                                    }
                                }
                                _ => { (badge("none")) }
                            }
                        }
                        td {
                            @match &d.selected {
                                Some(s) => {
                                    "v" (s.version)
                                    @if s.selection.is_none() { " (latest; none selected)" }
                                }
                                None => { "—" }
                            }
                        }
                        td {
                            (d.now.balloon.as_deref().unwrap_or("—"))
                        }
                        (warnings_count(d))
                    }
                }
            }
        }
    }
}
