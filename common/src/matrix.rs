//! Fixed-size dense matrices for the design library and the plant.
//!
//! `Mat<T, R, C>` wraps nalgebra's fixed-size `SMatrix` (column-major, on
//! the stack, no allocation, `no_std` with `libm`), so the same code runs on
//! the host and on the flight controller, and `.0` hands a matrix to any
//! nalgebra code. What the designs need is here with the project's own
//! numerics: the product through [`Real::dot`] (on the Cortex-M3 a fused,
//! zero-skipping dot product: nalgebra's would cost the TV-LQR more), an LU
//! solve with partial pivoting and its own singularity test, rank, and the
//! matrix exponential. (nalgebra's decompositions need `ComplexField`.)
//!
//! ```
//! use common::matrix::Mat;
//! let a = Mat::<f64, 2, 2>::from_rows([[0.0, 1.0], [0.0, 0.0]]);
//! let e = a.scale(0.5).exp();
//! assert!((e[(0, 1)] - 0.5).abs() < 1e-15);
//! ```

use crate::real::Real;
use core::ops::{Add, Index, IndexMut, Mul, Neg, Sub};
use nalgebra::{ArrayStorage, SMatrix};

/// A dense `R x C` matrix: a newtype over nalgebra's statically sized
/// (column-major) `SMatrix`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat<T, const R: usize, const C: usize>(pub SMatrix<T, R, C>);

/// A column vector.
pub type Vector<T, const N: usize> = Mat<T, N, 1>;

/// The matrix to be inverted or factorised is singular to working precision.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Singular;

impl<T: Real, const R: usize, const C: usize> Default for Mat<T, R, C> {
    fn default() -> Self {
        Self::zeros()
    }
}

impl<T: Real, const R: usize, const C: usize> Mat<T, R, C> {
    pub fn zeros() -> Self {
        Self(SMatrix::from_element(T::ZERO))
    }

    /// From row-major entries (transposed into nalgebra's column-major storage).
    pub const fn from_rows(m: [[T; C]; R]) -> Self {
        let mut cols = [[T::ZERO; R]; C];
        let mut i = 0;
        while i < R {
            let mut j = 0;
            while j < C {
                cols[j][i] = m[i][j];
                j += 1;
            }
            i += 1;
        }
        Self(SMatrix::from_array_storage(ArrayStorage(cols)))
    }

    /// The entries, row-major.
    pub fn to_rows(&self) -> [[T; C]; R] {
        let mut out = [[T::ZERO; C]; R];
        for i in 0..R {
            for j in 0..C {
                out[i][j] = self.0[(i, j)];
            }
        }
        out
    }

    pub fn from_fn(f: impl FnMut(usize, usize) -> T) -> Self {
        Self(SMatrix::from_fn(f))
    }

    /// Row `i`, copied out (the storage is column-major).
    pub fn row(&self, i: usize) -> [T; C] {
        let mut out = [T::ZERO; C];
        for j in 0..C {
            out[j] = self.0[(i, j)];
        }
        out
    }

    /// Column `j` as a slice (contiguous in the column-major storage).
    pub fn col_slice(&self, j: usize) -> &[T] {
        &self.0.as_slice()[j * R..(j + 1) * R]
    }

    pub fn transpose(&self) -> Mat<T, C, R> {
        Mat(self.0.transpose())
    }

    pub fn scale(&self, k: T) -> Self {
        Self(self.0 * k)
    }

    pub fn map(&self, f: impl FnMut(T) -> T) -> Self {
        Self(self.0.map(f))
    }

    /// Largest absolute entry.
    pub fn max_abs(&self) -> T {
        self.0.iter().fold(T::ZERO, |best, &v| best.max(v.abs()))
    }

    pub fn norm_fro(&self) -> T {
        self.0.iter().fold(T::ZERO, |s, &v| s + v * v).sqrt()
    }

    /// Maximum absolute row sum (the induced infinity norm).
    pub fn norm_inf(&self) -> T {
        let mut best = T::ZERO;
        for i in 0..R {
            let mut s = T::ZERO;
            for j in 0..C {
                s += self.0[(i, j)].abs();
            }
            best = best.max(s);
        }
        best
    }

    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }

    /// Copy a block of size `BR x BC` starting at (`r0`, `c0`).
    pub fn block<const BR: usize, const BC: usize>(&self, r0: usize, c0: usize) -> Mat<T, BR, BC> {
        Mat(self.0.fixed_view::<BR, BC>(r0, c0).into_owned())
    }

    /// Write `b` into this matrix with its top-left corner at (`r0`, `c0`).
    pub fn set_block<const BR: usize, const BC: usize>(&mut self, r0: usize, c0: usize, b: &Mat<T, BR, BC>) {
        self.0.fixed_view_mut::<BR, BC>(r0, c0).copy_from(&b.0);
    }

    pub fn column(&self, j: usize) -> Vector<T, R> {
        Mat(self.0.column(j).into_owned())
    }

    /// Rank by Gaussian elimination with full pivoting; entries below
    /// `tol * max_abs` count as zero.
    pub fn rank(&self, tol: T) -> usize {
        let mut a = self.0;
        let scale = self.max_abs();
        if scale == T::ZERO {
            return 0;
        }
        let thresh = tol * scale;
        let mut rank = 0;
        let mut used_col = [false; C];
        let mut used_row = [false; R];
        for _ in 0..R.min(C) {
            let (mut pi, mut pj, mut pv) = (0, 0, T::ZERO);
            for i in 0..R {
                if used_row[i] {
                    continue;
                }
                for j in 0..C {
                    if !used_col[j] && a[(i, j)].abs() > pv {
                        (pi, pj, pv) = (i, j, a[(i, j)].abs());
                    }
                }
            }
            if pv <= thresh {
                break;
            }
            used_row[pi] = true;
            used_col[pj] = true;
            rank += 1;
            for i in 0..R {
                if !used_row[i] {
                    let f = a[(i, pj)] / a[(pi, pj)];
                    for j in 0..C {
                        let v = a[(pi, j)];
                        a[(i, j)] -= f * v;
                    }
                }
            }
        }
        rank
    }
}

impl<T: Real, const N: usize> Mat<T, N, N> {
    pub fn identity() -> Self {
        Self::from_fn(|i, j| if i == j { T::ONE } else { T::ZERO })
    }

    pub fn diag(d: [T; N]) -> Self {
        Self::from_fn(|i, j| if i == j { d[i] } else { T::ZERO })
    }

    pub fn trace(&self) -> T {
        let mut s = T::ZERO;
        for i in 0..N {
            s += self.0[(i, i)];
        }
        s
    }

    /// Symmetric part, `(A + A^T) / 2`.
    pub fn symmetrize(&self) -> Self {
        Self((self.0 + self.0.transpose()) * T::from_f64(0.5))
    }

    /// LU factorisation with partial pivoting.
    pub fn lu(&self) -> Result<Lu<T, N>, Singular> {
        let mut a = self.0;
        let mut perm = [0usize; N];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        let scale = self.max_abs();
        if scale == T::ZERO || !scale.is_finite() {
            return Err(Singular);
        }
        let tiny = scale * T::EPSILON * T::from_f64(N as f64);
        for k in 0..N {
            let mut p = k;
            for i in k + 1..N {
                if a[(i, k)].abs() > a[(p, k)].abs() {
                    p = i;
                }
            }
            if a[(p, k)].abs() <= tiny {
                return Err(Singular);
            }
            a.swap_rows(k, p);
            perm.swap(k, p);
            let pivot = a[(k, k)];
            for i in k + 1..N {
                let f = a[(i, k)] / pivot;
                a[(i, k)] = f;
                for j in k + 1..N {
                    let v = a[(k, j)];
                    a[(i, j)] -= f * v;
                }
            }
        }
        Ok(Lu { lu: Mat(a), perm })
    }

    /// Solve `self * X = b`.
    pub fn solve<const M: usize>(&self, b: &Mat<T, N, M>) -> Result<Mat<T, N, M>, Singular> {
        Ok(self.lu()?.solve(b))
    }

    pub fn inverse(&self) -> Result<Self, Singular> {
        self.solve(&Self::identity())
    }

    pub fn determinant(&self) -> T {
        match self.lu() {
            Err(_) => T::ZERO,
            Ok(lu) => {
                let mut d = T::ONE;
                for i in 0..N {
                    d *= lu.lu[(i, i)];
                }
                // Sign of the permutation from its cycle count.
                let mut seen = [false; N];
                let mut odd = false;
                for i in 0..N {
                    if !seen[i] {
                        let mut j = i;
                        let mut len = 0;
                        while !seen[j] {
                            seen[j] = true;
                            j = lu.perm[j];
                            len += 1;
                        }
                        if len % 2 == 0 {
                            odd = !odd;
                        }
                    }
                }
                if odd { -d } else { d }
            }
        }
    }

    /// Matrix exponential by scaling and squaring with a degree-6 Padé
    /// approximant (Golub & Van Loan, alg. 11.3.1); accurate to about 1e-15
    /// relative for the small, well-scaled matrices of the design library.
    pub fn exp(&self) -> Self {
        let norm = self.norm_inf();
        let mut squarings = 0u32;
        let mut scale = T::ONE;
        let half = T::from_f64(0.5);
        while norm * scale > half {
            scale *= half;
            squarings += 1;
            if squarings > 60 {
                break;
            }
        }
        let a = self.scale(scale);
        // Padé(6,6) coefficients c_k = (12-k)! 6! / (12! k! (6-k)!).
        const C: [f64; 7] = [1.0, 0.5, 5.0 / 44.0, 1.0 / 66.0, 1.0 / 792.0, 1.0 / 15840.0, 1.0 / 665280.0];
        let id = Self::identity();
        let mut x = id;
        let mut n = id;
        let mut d = id;
        let mut sign = -T::ONE;
        for k in 1..7 {
            x = a * x;
            let cx = x.scale(T::from_f64(C[k]));
            n = n + cx;
            d = d + cx.scale(sign);
            sign = -sign;
        }
        let mut e = d.solve(&n).unwrap_or(id);
        for _ in 0..squarings {
            e = e * e;
        }
        e
    }
}

/// The factors of `P A = L U`, with unit diagonal `L` stored below `U`.
#[derive(Clone, Copy, Debug)]
pub struct Lu<T, const N: usize> {
    lu: Mat<T, N, N>,
    perm: [usize; N],
}

impl<T: Real, const N: usize> Lu<T, N> {
    pub fn solve<const M: usize>(&self, b: &Mat<T, N, M>) -> Mat<T, N, M> {
        let lu = &self.lu.0;
        let mut x = Mat::from_fn(|i, j| b.0[(self.perm[i], j)]);
        for c in 0..M {
            for i in 0..N {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= lu[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s;
            }
            for i in (0..N).rev() {
                let mut s = x[(i, c)];
                for k in i + 1..N {
                    s -= lu[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s / lu[(i, i)];
            }
        }
        x
    }
}

impl<T: Real, const R: usize, const C: usize> Index<(usize, usize)> for Mat<T, R, C> {
    type Output = T;
    #[inline]
    fn index(&self, ij: (usize, usize)) -> &T {
        &self.0[ij]
    }
}

impl<T: Real, const R: usize, const C: usize> IndexMut<(usize, usize)> for Mat<T, R, C> {
    #[inline]
    fn index_mut(&mut self, ij: (usize, usize)) -> &mut T {
        &mut self.0[ij]
    }
}

impl<T: Real, const R: usize, const C: usize> Add for Mat<T, R, C> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self(self.0 + o.0)
    }
}

impl<T: Real, const R: usize, const C: usize> Sub for Mat<T, R, C> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self(self.0 - o.0)
    }
}

impl<T: Real, const R: usize, const C: usize> Neg for Mat<T, R, C> {
    type Output = Self;
    fn neg(self) -> Self {
        Self(-self.0)
    }
}

impl<T: Real, const R: usize, const K: usize, const C: usize> Mul<Mat<T, K, C>> for Mat<T, R, K> {
    type Output = Mat<T, R, C>;
    /// Each entry is one [`Real::dot`]: for f32 a fused dot product that
    /// skips zeros for a few integer instructions (the models here are
    /// sparse: a 6x6 attitude model has 9 entries) and rounds once. The
    /// columns of `o` are contiguous in nalgebra's column-major storage;
    /// each row of `self` is gathered once.
    #[inline]
    fn mul(self, o: Mat<T, K, C>) -> Mat<T, R, C> {
        let mut out = Mat::<T, R, C>::zeros();
        let cols = o.0.as_slice();
        let mut row = [T::ZERO; K];
        for i in 0..R {
            for k in 0..K {
                row[k] = self.0[(i, k)];
            }
            for j in 0..C {
                out.0[(i, j)] = T::dot(&row, &cols[j * K..(j + 1) * K]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type M3 = Mat<f64, 3, 3>;

    #[test]
    fn solve_recovers_a_known_solution() {
        let a = M3::from_rows([[4.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 4.0]]);
        let x = Mat::<f64, 3, 1>::from_rows([[1.0], [2.0], [3.0]]);
        let b = a * x;
        let got = a.solve(&b).unwrap();
        assert!((got - x).max_abs() < 1e-14);
        assert!((a * a.inverse().unwrap() - M3::identity()).max_abs() < 1e-14);
    }

    #[test]
    fn a_singular_matrix_is_reported_not_divided_by() {
        let a = M3::from_rows([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]]);
        assert_eq!(a.inverse(), Err(Singular));
        assert_eq!(a.rank(1e-12), 2);
    }

    #[test]
    fn determinant_carries_the_permutation_sign() {
        let a = M3::from_rows([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]);
        assert!((a.determinant() + 2.0).abs() < 1e-15);
    }

    #[test]
    fn exp_of_a_rotation_generator_is_a_rotation() {
        let w = 0.7;
        let a = Mat::<f64, 2, 2>::from_rows([[0.0, -w], [w, 0.0]]);
        let e = a.exp();
        assert!((e[(0, 0)] - w.cos()).abs() < 1e-15);
        assert!((e[(1, 0)] - w.sin()).abs() < 1e-15);
        // A large norm exercises the squaring stage.
        let big = a.scale(40.0).exp();
        assert!((big[(0, 0)] - (40.0 * w).cos()).abs() < 1e-12);
    }
}
