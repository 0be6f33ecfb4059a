//! One numeric vocabulary for the whole toolkit: fixed-size, stack-allocated nalgebra types.

pub use nalgebra::{SMatrix, SVector, Vector3};

/// A joint-space vector of `N` entries (positions, velocities, torques).
pub type Vector<const N: usize> = SVector<f64, N>;
/// A square joint-space matrix (mass matrix, Coriolis matrix).
pub type Matrix<const N: usize> = SMatrix<f64, N, N>;
/// A task-space Jacobian: the task space is always 3-D (a planar robot has a zero `z` row).
pub type Jacobian<const N: usize> = SMatrix<f64, 3, N>;

/// `sgn` with `sgn(0) = 0`, as in the paper's (5) and (14).
#[inline]
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}
