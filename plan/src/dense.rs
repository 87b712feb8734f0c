//! A minimal dense row-major `f64` matrix for NMF and the POMDP code: just the
//! products they need, written as plain loops (sizes here are tens to a few
//! hundred; no BLAS dependency, keeping `nmf` dependency-free so it can move to
//! `roam-rl` as is).

use crate::error::PlanError;

#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Matrix {
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self { rows, cols, data: vec![0.0; rows * cols] }
    }
    /// From row-major data; errors when `data.len() != rows·cols`.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self, PlanError> {
        if data.len() != rows * cols {
            return Err(PlanError::shape("matrix data (rows·cols)", rows * cols, data.len()));
        }
        Ok(Self { rows, cols, data })
    }
    /// From columns of equal length.
    pub fn from_columns(cols: &[Vec<f64>]) -> Result<Self, PlanError> {
        let rows = cols.first().map_or(0, Vec::len);
        let mut m = Matrix::zeros(rows, cols.len());
        for (j, c) in cols.iter().enumerate() {
            if c.len() != rows {
                return Err(PlanError::shape("matrix column length", rows, c.len()));
            }
            for (i, v) in c.iter().enumerate() {
                m[(i, j)] = *v;
            }
        }
        Ok(m)
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn data(&self) -> &[f64] {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut [f64] {
        &mut self.data
    }
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
    pub fn column(&self, j: usize) -> Vec<f64> {
        (0..self.rows).map(|i| self[(i, j)]).collect()
    }
    pub fn transpose(&self) -> Matrix {
        let mut t = Matrix::zeros(self.cols, self.rows);
        for i in 0..self.rows {
            for j in 0..self.cols {
                t[(j, i)] = self[(i, j)];
            }
        }
        t
    }
    /// `self · o`.
    pub fn mul(&self, o: &Matrix) -> Matrix {
        assert_eq!(self.cols, o.rows, "matrix product shapes");
        let mut r = Matrix::zeros(self.rows, o.cols);
        for i in 0..self.rows {
            let out = &mut r.data[i * o.cols..(i + 1) * o.cols];
            for (k, a) in self.row(i).iter().enumerate() {
                if *a != 0.0 {
                    for (x, b) in out.iter_mut().zip(o.row(k)) {
                        *x += a * b;
                    }
                }
            }
        }
        r
    }
    /// `selfᵀ · o` without forming the transpose.
    pub fn tmul(&self, o: &Matrix) -> Matrix {
        assert_eq!(self.rows, o.rows, "matrix product shapes");
        let mut r = Matrix::zeros(self.cols, o.cols);
        for k in 0..self.rows {
            for (i, a) in self.row(k).iter().enumerate() {
                if *a != 0.0 {
                    let out = &mut r.data[i * o.cols..(i + 1) * o.cols];
                    for (x, b) in out.iter_mut().zip(o.row(k)) {
                        *x += a * b;
                    }
                }
            }
        }
        r
    }
    /// `self · oᵀ`.
    pub fn mult(&self, o: &Matrix) -> Matrix {
        assert_eq!(self.cols, o.cols, "matrix product shapes");
        let mut r = Matrix::zeros(self.rows, o.rows);
        for i in 0..self.rows {
            for j in 0..o.rows {
                r[(i, j)] = self.row(i).iter().zip(o.row(j)).map(|(a, b)| a * b).sum();
            }
        }
        r
    }
    /// `self · v`.
    pub fn mul_vec(&self, v: &[f64]) -> Vec<f64> {
        (0..self.rows).map(|i| self.row(i).iter().zip(v).map(|(a, b)| a * b).sum()).collect()
    }
    /// `selfᵀ · v`.
    pub fn tmul_vec(&self, v: &[f64]) -> Vec<f64> {
        let mut r = vec![0.0; self.cols];
        for (i, vi) in v.iter().enumerate() {
            for (x, a) in r.iter_mut().zip(self.row(i)) {
                *x += a * vi;
            }
        }
        r
    }
    /// Frobenius norm of `self − o`.
    pub fn frobenius_distance(&self, o: &Matrix) -> f64 {
        self.data.iter().zip(&o.data).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()
    }
    pub fn frobenius_norm(&self) -> f64 {
        self.data.iter().map(|a| a * a).sum::<f64>().sqrt()
    }
}

/// Solves `A·X = B` (A square) by Gaussian elimination with partial pivoting;
/// `None` when A is singular to working precision.
pub fn solve(a: &Matrix, b: &Matrix) -> Option<Matrix> {
    let n = a.rows();
    assert!(a.cols() == n && b.rows() == n, "solve shapes");
    let (mut a, mut x) = (a.clone(), b.clone());
    let scale = a.data().iter().fold(0.0f64, |m, v| m.max(v.abs())).max(f64::MIN_POSITIVE);
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[(i, c)].abs().total_cmp(&a[(j, c)].abs()))?;
        if a[(p, c)].abs() <= 1e-13 * scale {
            return None;
        }
        if p != c {
            for j in 0..n {
                a.data.swap(p * n + j, c * n + j);
            }
            for j in 0..x.cols {
                x.data.swap(p * x.cols + j, c * x.cols + j);
            }
        }
        for i in (c + 1)..n {
            let f = a[(i, c)] / a[(c, c)];
            if f != 0.0 {
                for j in c..n {
                    a[(i, j)] -= f * a[(c, j)];
                }
                for j in 0..x.cols {
                    x[(i, j)] -= f * x[(c, j)];
                }
            }
        }
    }
    for c in (0..n).rev() {
        for j in 0..x.cols {
            let mut v = x[(c, j)];
            for k in (c + 1)..n {
                v -= a[(c, k)] * x[(k, j)];
            }
            x[(c, j)] = v / a[(c, c)];
        }
    }
    Some(x)
}

impl std::ops::Index<(usize, usize)> for Matrix {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[i * self.cols + j]
    }
}
impl std::ops::IndexMut<(usize, usize)> for Matrix {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        &mut self.data[i * self.cols + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn products_agree() {
        let a = Matrix::from_vec(2, 3, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        let b = Matrix::from_vec(3, 2, vec![1.0, 0.0, -1.0, 2.0, 0.5, 1.0]).unwrap();
        let ab = a.mul(&b);
        assert_eq!(ab.data(), &[0.5, 7.0, 2.0, 16.0]);
        assert_eq!(a.transpose().tmul(&b), ab);
        assert_eq!(a.mult(&b.transpose()), ab);
        assert_eq!(a.mul_vec(&[1.0, 1.0, 1.0]), vec![6.0, 15.0]);
        assert_eq!(a.tmul_vec(&[1.0, 1.0]), vec![5.0, 7.0, 9.0]);
        assert!(Matrix::from_vec(2, 2, vec![1.0]).is_err());
        let m = Matrix::from_vec(3, 3, vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0]).unwrap();
        let rhs = Matrix::from_vec(3, 1, vec![1.0, 2.0, 3.0]).unwrap();
        let x = solve(&m, &rhs).unwrap();
        assert!(m.mul(&x).frobenius_distance(&rhs) < 1e-12);
        assert!(solve(&Matrix::zeros(2, 2), &Matrix::zeros(2, 1)).is_none());
    }
}
