//! The selection log's hash chain (tamper evidence). Each entry stores
//! `prev_sha256`, the `entry_sha256` of the entry before it in its launch
//! (for `seq` 1: [`GENESIS`]), and its own `entry_sha256`: the SHA-256 of
//! its canonical bytes, [`canonical_bytes`]. Changing any stored field of
//! an entry changes its hash, which no longer matches what the next entry
//! stores (or, for the newest entry, what it stores itself); `chango
//! verify` recomputes the chain (ARCHITECTURE.md, "The selection log's
//! chain"). Whoever can write the database can also recompute every hash:
//! the chain shows a change made past the service (a hand edit, a bad
//! restore, a disk fault), it does not stop one.

use sha2::{Digest, Sha256};

use super::SelectionRecord;

/// `prev_sha256` of a launch's first entry: 64 zeros.
pub const GENESIS: &str = "0000000000000000000000000000000000000000000000000000000000000000";

/// The first element of every entry's canonical array: names the format,
/// so a later change of the fields is a new tag, never a silent reuse.
pub const TAG: &str = "chango-selection-v1";

/// The fields an entry's hash covers, as stored.
#[derive(Debug, Clone, Copy)]
pub struct EntryFields<'a> {
    /// Launch id.
    pub launch: &'a str,
    /// 1, 2, 3, … per launch.
    pub seq: i64,
    /// The version selected.
    pub version: i64,
    /// That version's Chi Table SHA-256, as copied into the entry.
    pub chi_table_sha256: &'a str,
    /// The note.
    pub note: &'a str,
    /// The token's label.
    pub selected_by: &'a str,
    /// The token's role.
    pub role: &'a str,
    /// When (RFC 3339, as stored).
    pub created_at: &'a str,
    /// What it was confirmed over (the stored JSON text), or none.
    pub over_no_go: Option<&'a str>,
    /// The previous entry's `entry_sha256` ([`GENESIS`] for seq 1).
    pub prev_sha256: &'a str,
}

impl<'a> EntryFields<'a> {
    /// The fields of a stored entry.
    pub fn of(s: &'a SelectionRecord) -> EntryFields<'a> {
        EntryFields {
            launch: &s.launch,
            seq: s.seq,
            version: s.version,
            chi_table_sha256: &s.chi_table_sha256,
            note: &s.note,
            selected_by: &s.selected_by,
            role: &s.role,
            created_at: &s.created_at,
            over_no_go: s.over_no_go.as_deref(),
            prev_sha256: &s.prev_sha256,
        }
    }
}

/// An entry's canonical bytes: the UTF-8 of the compact JSON array
/// `["chango-selection-v1", launch, seq, version, chi_table_sha256, note,
/// selected_by, role, created_at, over_no_go, prev_sha256]`: numbers as
/// decimal integers, `over_no_go` the stored text as a JSON string or
/// `null`, no whitespace between tokens, strings escaped as RFC 8259's
/// minimum (`\"`, `\\`, `\b \f \n \r \t`, other control characters as
/// `\u00xx` in lower-case hex, everything else as itself in UTF-8), which
/// is what `serde_json::to_vec` writes.
pub fn canonical_bytes(e: &EntryFields<'_>) -> Vec<u8> {
    let v = serde_json::json!([
        TAG,
        e.launch,
        e.seq,
        e.version,
        e.chi_table_sha256,
        e.note,
        e.selected_by,
        e.role,
        e.created_at,
        e.over_no_go,
        e.prev_sha256,
    ]);
    serde_json::to_vec(&v).unwrap_or_default()
}

/// An entry's `entry_sha256`: lower-case hex SHA-256 of its canonical bytes.
pub fn entry_sha256(e: &EntryFields<'_>) -> String {
    let digest = Sha256::digest(canonical_bytes(e));
    let mut out = String::with_capacity(64);
    for b in digest {
        out.push_str(&format!("{b:02x}"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields<'a>(note: &'a str, prev: &'a str) -> EntryFields<'a> {
        EntryFields {
            launch: "L",
            seq: 1,
            version: 2,
            chi_table_sha256: "ab",
            note,
            selected_by: "ann",
            role: "designer",
            created_at: "2026-12-24T10:00:00Z",
            over_no_go: None,
            prev_sha256: prev,
        }
    }

    /// The canonical bytes are exactly the documented array, a note's
    /// newline and quote escaped; the hash is SHA-256 of those bytes
    /// (checked against sha2 on the literal text, not on our function).
    #[test]
    fn canonical_bytes_are_the_documented_array() {
        let f = fields("line \"one\"\nline two", GENESIS);
        let text = String::from_utf8(canonical_bytes(&f)).unwrap();
        let expected = format!(
            "[\"chango-selection-v1\",\"L\",1,2,\"ab\",\"line \\\"one\\\"\\nline two\",\"ann\",\"designer\",\"2026-12-24T10:00:00Z\",null,\"{GENESIS}\"]"
        );
        assert_eq!(text, expected);
        let by_hand = Sha256::digest(expected.as_bytes());
        let hex: String = by_hand.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(entry_sha256(&f), hex);
    }

    /// Every field is covered: changing any one changes the hash.
    #[test]
    fn every_field_changes_the_hash() {
        let base = fields("n", GENESIS);
        let h = entry_sha256(&base);
        let over = "{\"balloon_id\":\"B\"}";
        let variants = [
            EntryFields {
                launch: "M",
                ..base
            },
            EntryFields { seq: 2, ..base },
            EntryFields { version: 3, ..base },
            EntryFields {
                chi_table_sha256: "ac",
                ..base
            },
            EntryFields { note: "m", ..base },
            EntryFields {
                selected_by: "bob",
                ..base
            },
            EntryFields {
                role: "reader",
                ..base
            },
            EntryFields {
                created_at: "2026-12-24T10:00:01Z",
                ..base
            },
            EntryFields {
                over_no_go: Some(over),
                ..base
            },
            EntryFields {
                prev_sha256: "1",
                ..base
            },
        ];
        for v in variants {
            assert_ne!(entry_sha256(&v), h, "{v:?}");
        }
    }
}
