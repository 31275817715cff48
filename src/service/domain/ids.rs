//! The id rule of launches, balloons, missions and keys, shared by the
//! requests ([`super::request`]) and the mission files
//! ([`super::missions`]).

use super::error::AppError;

/// Longest id (launch, balloon, mission).
pub const MAX_ID_LEN: usize = 64;

/// Ids in URLs and keys: 1-64 of `A-Z a-z 0-9 . _ -`, not starting with `.`.
pub fn is_valid_id(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_ID_LEN
        && !s.starts_with('.')
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_' || b == b'-')
}

/// Check an id, naming the field.
pub fn check_id(field: &str, s: &str) -> Result<(), AppError> {
    if is_valid_id(s) {
        Ok(())
    } else {
        Err(AppError::invalid(
            field,
            format!("must be 1-{MAX_ID_LEN} characters of A-Z a-z 0-9 . _ - not starting with '.' (got {s:?})"),
        ))
    }
}
