//! CSR arrays for PETSc (PetscInt is i32), sized from per-row counts, with each row's
//! column and value slices handed out so rows can be filled in parallel.

#[derive(Debug, Clone, Default)]
pub struct Csr {
    pub row_ptr: Vec<i32>,
    pub cols: Vec<i32>,
    pub vals: Vec<f64>,
}

impl Csr {
    pub fn with_counts(counts: &[i32]) -> Csr {
        let mut row_ptr = Vec::with_capacity(counts.len() + 1);
        row_ptr.push(0i32);
        for c in counts {
            row_ptr.push(row_ptr.last().unwrap() + c);
        }
        let nnz = *row_ptr.last().unwrap() as usize;
        Csr { row_ptr, cols: vec![0; nnz], vals: vec![0.0; nnz] }
    }

    /// Disjoint (columns, values) slices, one per row.
    pub fn rows_mut(&mut self) -> Vec<(&mut [i32], &mut [f64])> {
        let mut rows = Vec::with_capacity(self.row_ptr.len().saturating_sub(1));
        let (mut cr, mut vr) = (self.cols.as_mut_slice(), self.vals.as_mut_slice());
        for w in self.row_ptr.windows(2) {
            let c = (w[1] - w[0]) as usize;
            let (ch, ct) = cr.split_at_mut(c);
            let (vh, vt) = vr.split_at_mut(c);
            rows.push((ch, vh));
            cr = ct;
            vr = vt;
        }
        rows
    }
}
