//! The constraint rows of the model as they are laid out at build: each
//! joint and driver appends its primitives, rows numbered consecutively.

use crate::constraint::Primitive;

/// Primitives with their first row, and the row range of every named
/// constraint (joints, then drivers).
#[derive(Debug, Default)]
pub(super) struct RowLayout {
    /// Primitives with their first row.
    pub prims: Vec<(Primitive, usize)>,
    /// Name, first row and row count of each joint and driver.
    pub names: Vec<(String, usize, usize)>,
    /// Rows so far.
    pub m: usize,
}

impl RowLayout {
    /// Appends `p` at the next free row.
    pub fn push(&mut self, p: Primitive) {
        let r = p.rows();
        self.prims.push((p, self.m));
        self.m += r;
    }

    /// Records that `name` owns the rows from `row0` to the current end;
    /// returns `(row0, count)`.
    pub fn close(&mut self, name: &str, row0: usize) -> (usize, usize) {
        let rows = self.m - row0;
        self.names.push((name.to_string(), row0, rows));
        (row0, rows)
    }
}
