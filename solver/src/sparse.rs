//! Fixed sparsity patterns: triplets mapped once to compressed-column
//! storage, then refilled every iteration without re-sorting.

/// A compressed-column pattern built from a triplet list, with the position
/// of every triplet in the value array (duplicates share a position and are
/// summed on fill).
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    /// Rows.
    pub nrows: usize,
    /// Columns.
    pub ncols: usize,
    /// Column pointers (`ncols + 1`).
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Stored-entry position of each triplet, in triplet order.
    pub map: Vec<usize>,
}

impl Pattern {
    /// Build from `(row, col)` triplets (duplicates allowed).
    pub fn new(nrows: usize, ncols: usize, rows: &[usize], cols: &[usize]) -> Self {
        assert_eq!(rows.len(), cols.len());
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_unstable_by_key(|&k| (cols[k], rows[k]));
        let mut colptr = vec![0usize; ncols + 1];
        let mut rowval = Vec::with_capacity(rows.len());
        let mut map = vec![0usize; rows.len()];
        let mut last: Option<(usize, usize)> = None;
        for &k in &order {
            let key = (cols[k], rows[k]);
            debug_assert!(rows[k] < nrows && cols[k] < ncols);
            if last != Some(key) {
                rowval.push(rows[k]);
                colptr[cols[k] + 1] += 1;
                last = Some(key);
            }
            map[k] = rowval.len() - 1;
        }
        for c in 0..ncols {
            colptr[c + 1] += colptr[c];
        }
        Self {
            nrows,
            ncols,
            colptr,
            rowval,
            map,
        }
    }

    /// Stored entries.
    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// Sum triplet values (in triplet order) into stored-entry values.
    pub fn fill(&self, triplet_values: &[f64], nzval: &mut [f64]) {
        nzval.iter_mut().for_each(|v| *v = 0.0);
        for (k, v) in triplet_values.iter().enumerate() {
            nzval[self.map[k]] += v;
        }
    }

    /// `y += Mᵀ x` for stored values `nzval` (`x` of length `nrows`).
    pub fn tr_mul_add(&self, nzval: &[f64], x: &[f64], y: &mut [f64]) {
        for c in 0..self.ncols {
            let mut s = 0.0;
            for p in self.colptr[c]..self.colptr[c + 1] {
                s += nzval[p] * x[self.rowval[p]];
            }
            y[c] += s;
        }
    }

    /// `y += M x` for stored values `nzval` (`x` of length `ncols`).
    pub fn mul_add(&self, nzval: &[f64], x: &[f64], y: &mut [f64]) {
        for c in 0..self.ncols {
            for p in self.colptr[c]..self.colptr[c + 1] {
                y[self.rowval[p]] += nzval[p] * x[c];
            }
        }
    }
}
