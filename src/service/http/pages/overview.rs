//! The launches with their verdict now: the overview at the top of the
//! operations page, from each launch's board data. Each verdict says when
//! and on which balloon it was judged, with its age (kept current by the
//! page's script from `data-at`); a check not made yet is PENDING, never
//! a word from another balloon.

use maud::{html, Markup};

use super::badge;
use crate::service::base::time::parse_rfc3339;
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

/// How long ago `at` (RFC 3339) was at `now` (RFC 3339): "8 s ago",
/// "3 min ago", "2 h ago"; empty when either does not parse.
pub fn ago(now: &str, at: &str) -> String {
    let (Ok(n), Ok(a)) = (parse_rfc3339(now), parse_rfc3339(at)) else {
        return String::new();
    };
    let s = (n - a).whole_seconds().max(0);
    match s {
        0..120 => format!("{s} s ago"),
        120..7200 => format!("{} min ago", (s + 30) / 60),
        _ => format!("{} h ago", (s + 1800) / 3600),
    }
}

/// The time of day of an RFC 3339 time, `HH:MM:SS Z`.
pub fn clock(t: &str) -> String {
    match t.get(11..19) {
        Some(h) => format!("{h} Z"),
        None => t.to_string(),
    }
}

/// "checked on B-0002 at 14:05:12 Z, 8 s ago": when and where a verdict
/// was judged (the age in a span the page's script keeps current).
fn judged_when(now: &str, balloon: Option<&str>, at: &str) -> Markup {
    html! {
        span class="age" data-at=(at) {
            "checked on " (balloon.unwrap_or("—")) " at " (clock(at)) ", "
            span class="ago" { (ago(now, at)) }
        }
    }
}

/// The overview table of `boards` (one per launch, in listing order) as
/// of `now` (RFC 3339).
pub fn overview(boards: &[BoardData], now: &str) -> Markup {
    html! {
        section id="boards" {
            h2 { "Launch-day boards" }
            table {
                tr { th { "launch" } th { "verdict now" } th { "judged" } th { "selected table" } th { "newest balloon" } th { "warnings" } }
                @if boards.is_empty() {
                    tr { td colspan="6" { "no launches yet" } }
                }
                @for d in boards {
                    tr class="launch" data-launch=(d.launch) {
                        td { a href={ "/launches/" (d.launch) } { (d.launch) } }
                        td class="verdict-now" {
                            @match (d.now.kind, &d.now.cell) {
                                (NowKind::Checked, Some(c)) if c.verdict == "PENDING" => {
                                    span class="badge none" data-verdict="pending" { "PENDING" }
                                    br; span class="muted" { "v" (c.version) " " (c.deterministic) " as measured; statistical check pending" }
                                }
                                (NowKind::Checked, Some(c)) => { (badge(&c.verdict)) }
                                (NowKind::Pending, _) => {
                                    span class="badge none" data-verdict="pending" { "PENDING" }
                                    br; span class="muted" { "v" (d.now.version.unwrap_or(0)) " not checked on the newest balloon yet" }
                                }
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
                            @match &d.now.cell {
                                Some(c) if !c.at.is_empty() => { (judged_when(now, d.now.balloon.as_deref(), &c.at)) }
                                _ => { "—" }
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

#[cfg(test)]
mod tests {
    use super::ago;

    #[test]
    fn ages_are_seconds_then_minutes_then_hours() {
        let at = "2026-11-01T14:05:00.000000Z";
        assert_eq!(ago("2026-11-01T14:05:08.400000Z", at), "8 s ago");
        assert_eq!(ago("2026-11-01T14:06:59.000000Z", at), "119 s ago");
        assert_eq!(ago("2026-11-01T14:08:00.000000Z", at), "3 min ago");
        assert_eq!(ago("2026-11-01T17:05:00.000000Z", at), "3 h ago");
        // A clock a little behind the stored time: never a negative age.
        assert_eq!(ago("2026-11-01T14:04:59.000000Z", at), "0 s ago");
        assert_eq!(ago("now", at), "");
    }
}
