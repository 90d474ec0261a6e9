//! The derivative of every motion's value over `(params, joints)` in a kinematic tree, stored the way
//! it is: a few entries per motion (its parameter, gain, joint, non-linearity, backlash), and a dense
//! row only for the compliant motions, whose deflection depends on almost everything. A dense
//! `motions × (params + joints)` matrix spent most of the tree's Jacobian time on zeros.

/// `∂value_e / ∂x_c` for every motion `e`.
#[derive(Debug, Clone, Default)]
pub(crate) struct ValueGrad {
    /// Number of columns (params + joints).
    nv: usize,
    /// Sparse entries `(column, value)` of all rows, row after row (a column may repeat).
    entries: Vec<(usize, f64)>,
    /// Where each row's entries start in `entries` (one more than rows: the end).
    starts: Vec<usize>,
    /// The rows made dense (compliant motions): `(row, values)` with `nv` values each.
    dense: Vec<(usize, Vec<f64>)>,
    /// Dense rows of earlier uses, for their memory.
    spare: Vec<Vec<f64>>,
    /// Index into `dense` of each row made dense ([`NOT_DENSE`] otherwise; rows past its end are not).
    dense_of: Vec<usize>,
}

/// Marks a row that is not dense in [`ValueGrad::dense_of`].
const NOT_DENSE: usize = usize::MAX;

impl ValueGrad {
    /// Empties the gradient for `rows` rows over `nv` columns (filled in order by [`ValueGrad::push`]),
    /// keeping its memory.
    pub(crate) fn reset(&mut self, rows: usize, nv: usize) {
        self.nv = nv;
        self.entries.clear();
        self.entries.reserve(4 * rows);
        self.starts.clear();
        self.starts.push(0);
        self.spare.extend(self.dense.drain(..).map(|(_, row)| row));
        self.dense_of.clear();
    }

    /// Adds `v` at column `col` of the current (last started) row.
    pub(crate) fn push(&mut self, col: usize, v: f64) {
        self.entries.push((col, v));
    }

    /// Closes the current row.
    pub(crate) fn end_row(&mut self) {
        self.starts.push(self.entries.len());
    }

    /// The sparse entries of row `e` (without any dense part).
    pub(crate) fn sparse_row(&self, e: usize) -> &[(usize, f64)] {
        match (self.starts.get(e), self.starts.get(e + 1)) {
            (Some(&a), Some(&b)) => &self.entries[a..b],
            _ => &[],
        }
    }

    /// `out += s · row e` over the sparse entries (`out` has `nv` values).
    pub(crate) fn add_sparse_scaled_row(&self, e: usize, s: f64, out: &mut [f64]) {
        for &(c, v) in self.sparse_row(e) {
            if let Some(x) = out.get_mut(c) {
                *x += s * v;
            }
        }
    }

    /// Makes row `e` dense: its sparse entries plus `extra` (`nv` values).
    /// (A row made dense twice gets both extras.)
    pub(crate) fn set_dense(&mut self, e: usize, extra: impl Iterator<Item = f64>) {
        let at = self.dense_of.get(e).copied().unwrap_or(NOT_DENSE);
        if let Some((_, row)) = self.dense.get_mut(at) {
            for (x, v) in row.iter_mut().zip(extra) {
                *x += v;
            }
            return;
        }
        let mut row = self.spare.pop().unwrap_or_default();
        row.clear();
        row.extend(extra.take(self.nv));
        row.resize(self.nv, 0.0);
        for &(c, v) in self.sparse_row(e) {
            if let Some(x) = row.get_mut(c) {
                *x += v;
            }
        }
        if self.dense_of.len() <= e {
            self.dense_of.resize(e + 1, NOT_DENSE);
        }
        self.dense_of[e] = self.dense.len();
        self.dense.push((e, row));
    }

    /// Row `e` in full (`nv` values) if it was made dense.
    pub(crate) fn dense_row(&self, e: usize) -> Option<&[f64]> {
        let at = self.dense_of.get(e).copied().unwrap_or(NOT_DENSE);
        self.dense.get(at).map(|(_, row)| row.as_slice())
    }

    /// Calls `f(column, value)` for every non-zero entry of row `e` (dense rows in full).
    pub(crate) fn for_each(&self, e: usize, mut f: impl FnMut(usize, f64)) {
        if let Some(row) = self.dense_row(e) {
            for (c, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    f(c, v);
                }
            }
            return;
        }
        for &(c, v) in self.sparse_row(e) {
            f(c, v);
        }
    }
}
