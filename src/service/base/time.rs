//! Timestamps: UTC, RFC 3339 with microseconds, fixed width so that text
//! order is time order in the store.

use time::format_description::well_known::Rfc3339;
use time::macros::format_description;
use time::OffsetDateTime;

/// Now, e.g. `2026-11-01T14:05:00.123456Z`.
pub fn now_rfc3339() -> String {
    format_utc(OffsetDateTime::now_utc())
}

/// A UTC time in the store's fixed-width form.
pub fn format_utc(t: OffsetDateTime) -> String {
    let f =
        format_description!("[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:6]Z");
    t.to_offset(time::UtcOffset::UTC)
        .format(&f)
        .unwrap_or_else(|_| "1970-01-01T00:00:00.000000Z".to_string())
}

/// Parse an RFC 3339 time (any offset).
pub fn parse_rfc3339(s: &str) -> Result<OffsetDateTime, String> {
    OffsetDateTime::parse(s, &Rfc3339)
        .map_err(|e| format!("must be an RFC 3339 time such as 2026-11-01T14:05:00Z ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_width_utc() {
        let t = parse_rfc3339("2026-11-01T09:05:00-05:00").unwrap();
        assert_eq!(format_utc(t), "2026-11-01T14:05:00.000000Z");
        assert_eq!(now_rfc3339().len(), 27);
        assert!(parse_rfc3339("yesterday").is_err());
    }
}
