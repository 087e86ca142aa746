//! The cubic B-spline kernel of the deck (eq. 4).
//!
//! $W(r,h) = \Xi_D h^{-D} f(q)$, $q = r/h$, with $f(q) = 1 - \tfrac32 q^2 + \tfrac34 q^3$ on
//! $[0,1]$, $\tfrac14 (2-q)^3$ on $[1,2]$, zero beyond; $\Xi_D = 2/3,\ 10/(7\pi),\ 1/\pi$ in
//! 1D, 2D, 3D. The deck prints $\Xi_1 = 3/2$; $\int W = 1$ requires $2/3$ (tested).
//!
//! # References
//! Monaghan & Lattanzio (1985); Lukyanov & Vuik, slide deck eq. (4); docs/method.md §2.

use super::Kernel;
use std::f64::consts::PI;

/// The cubic B-spline, support $2h$.
#[derive(Clone, Copy, Debug, Default)]
pub struct CubicSpline;

impl CubicSpline {
    #[inline]
    fn xi<const D: usize>() -> f64 {
        match D {
            1 => 2.0 / 3.0,
            2 => 10.0 / (7.0 * PI),
            3 => 1.0 / PI,
            _ => panic!("CubicSpline: dimension {D} is not 1, 2 or 3"),
        }
    }
}

impl Kernel for CubicSpline {
    #[inline]
    fn support(&self) -> f64 {
        2.0
    }

    #[inline]
    fn value<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        let f = if q < 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else if q < 2.0 {
            0.25 * (2.0 - q).powi(3)
        } else {
            0.0
        };
        Self::xi::<D>() / h.powi(D as i32) * f
    }

    #[inline]
    fn derivative<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        let df = if q < 1.0 {
            -3.0 * q + 2.25 * q * q
        } else if q < 2.0 {
            -0.75 * (2.0 - q).powi(2)
        } else {
            0.0
        };
        Self::xi::<D>() / h.powi(D as i32 + 1) * df
    }

    #[inline]
    fn weight<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        let phi = if q < 1.0 {
            3.0 - 2.25 * q
        } else if q < 2.0 {
            0.75 * (2.0 - q).powi(2) / q
        } else {
            0.0
        };
        Self::xi::<D>() / h.powi(D as i32 + 2) * phi
    }
}
