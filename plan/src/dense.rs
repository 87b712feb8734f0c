//! plan's dense linear algebra, on nalgebra: [`Matrix`] is `nalgebra::DMatrix<f64>`
//! (column-major), used by NMF ([`crate::nmf`]) and the POMDP belief compression
//! ([`crate::pomdp::compression`]). This module adds only what nalgebra does not
//! say the way plan needs it: constructors that return a [`PlanError`] naming the
//! shape instead of panicking, and a linear solve that refuses a system singular
//! to working precision (nalgebra's LU gives up only on an exact zero pivot).

use crate::error::PlanError;
use nalgebra::DVectorView;

/// A dense `f64` matrix.
pub type Matrix = nalgebra::DMatrix<f64>;

/// From row-major data; errors when `data.len() != rows·cols`.
pub fn from_row_major(rows: usize, cols: usize, data: &[f64]) -> Result<Matrix, PlanError> {
    if data.len() != rows * cols {
        return Err(PlanError::shape("matrix data (rows·cols)", rows * cols, data.len()));
    }
    Ok(Matrix::from_row_slice(rows, cols, data))
}

/// From columns of equal length.
pub fn from_columns(cols: &[Vec<f64>]) -> Result<Matrix, PlanError> {
    let rows = cols.first().map_or(0, Vec::len);
    if let Some(c) = cols.iter().find(|c| c.len() != rows) {
        return Err(PlanError::shape("matrix column length", rows, c.len()));
    }
    Ok(Matrix::from_iterator(rows, cols.len(), cols.iter().flatten().copied()))
}

/// `M·v` as a new vector (`v.len() == M.ncols()`).
pub fn mul_vec(m: &Matrix, v: &[f64]) -> Vec<f64> {
    (m * DVectorView::from_slice(v, v.len())).data.into()
}

/// `Mᵀ·v` as a new vector (`v.len() == M.nrows()`), without forming the transpose.
pub fn tr_mul_vec(m: &Matrix, v: &[f64]) -> Vec<f64> {
    m.tr_mul(&DVectorView::from_slice(v, v.len())).data.into()
}

/// Solves `A·X = B` (A square) by LU decomposition with partial pivoting; `None`
/// when a pivot is below `1e-13` of A's largest entry (singular to working
/// precision).
pub fn solve(a: &Matrix, b: &Matrix) -> Option<Matrix> {
    assert!(a.is_square() && b.nrows() == a.nrows(), "solve shapes");
    let scale = a.amax().max(f64::MIN_POSITIVE);
    let lu = a.clone().lu();
    if lu.u().diagonal().iter().any(|p| p.abs() <= 1e-13 * scale) {
        return None;
    }
    lu.solve(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructors_check_shapes_and_solve_refuses_singular_systems() {
        let a = from_row_major(2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(a[(1, 0)], 4.0);
        assert_eq!(from_columns(&[vec![1.0, 4.0], vec![2.0, 5.0], vec![3.0, 6.0]]).unwrap(), a);
        assert!(from_row_major(2, 2, &[1.0]).is_err());
        assert!(from_columns(&[vec![1.0], vec![1.0, 2.0]]).is_err());
        let m = from_row_major(3, 3, &[0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0]).unwrap();
        let rhs = from_row_major(3, 1, &[1.0, 2.0, 3.0]).unwrap();
        let x = solve(&m, &rhs).unwrap();
        assert!((&m * &x - &rhs).norm() < 1e-12);
        assert_eq!(mul_vec(&a, &[1.0, 1.0, 1.0]), vec![6.0, 15.0]);
        assert_eq!(tr_mul_vec(&a, &[1.0, 1.0]), vec![5.0, 7.0, 9.0]);
        assert!(solve(&Matrix::zeros(2, 2), &Matrix::zeros(2, 1)).is_none());
    }
}
