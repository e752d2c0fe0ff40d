//! Names that become CSV column headers (`<body>_x`, `spring:<name>`) may
//! hold only characters that need no quoting there.

use super::Checker;

/// Whether `name` is one or more of `A-Z a-z 0-9 _ . -`.
pub fn is_csv_safe_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || matches!(ch, '_' | '.' | '-'))
}

/// Refuses a name that would break a CSV header (a comma, quote, space or
/// line break, or anything beyond `[A-Za-z0-9_.-]`).
pub(super) fn check_csv_name(c: &mut Checker, key: &str, name: &str) {
    if !is_csv_safe_name(name) {
        c.push(
            key,
            format!(
                "may hold only letters, digits, '_', '.' and '-' (it names CSV columns), got {name:?}"
            ),
        );
    }
}
