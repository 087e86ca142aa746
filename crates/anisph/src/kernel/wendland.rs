//! Wendland's $C^2$ kernel with support $2h$.
//!
//! 2D/3D: $W = \alpha_D h^{-D} (1 - q/2)^4 (2q + 1)$, $\alpha_2 = 7/(4\pi)$,
//! $\alpha_3 = 21/(16\pi)$. 1D: $W = \tfrac58 h^{-1} (1 - q/2)^3 (\tfrac32 q + 1)$.
//!
//! # References
//! H. Wendland, Adv. Comput. Math. 4 (1995) 389–396; Dehnen & Aly, MNRAS 425 (2012).

use super::Kernel;
use std::f64::consts::PI;

/// Wendland $C^2$, support $2h$.
#[derive(Clone, Copy, Debug, Default)]
pub struct WendlandC2;

impl WendlandC2 {
    #[inline]
    fn alpha<const D: usize>() -> f64 {
        match D {
            1 => 5.0 / 8.0,
            2 => 7.0 / (4.0 * PI),
            3 => 21.0 / (16.0 * PI),
            _ => panic!("WendlandC2: dimension {D} is not 1, 2 or 3"),
        }
    }
}

impl Kernel for WendlandC2 {
    #[inline]
    fn support(&self) -> f64 {
        2.0
    }

    #[inline]
    fn value<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let f = if D == 1 {
            t.powi(3) * (1.5 * q + 1.0)
        } else {
            t.powi(4) * (2.0 * q + 1.0)
        };
        Self::alpha::<D>() / h.powi(D as i32) * f
    }

    #[inline]
    fn derivative<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let df = if D == 1 {
            -3.0 * q * t * t
        } else {
            -5.0 * q * t.powi(3)
        };
        Self::alpha::<D>() / h.powi(D as i32 + 1) * df
    }

    #[inline]
    fn weight<const D: usize>(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let phi = if D == 1 { 3.0 * t * t } else { 5.0 * t.powi(3) };
        Self::alpha::<D>() / h.powi(D as i32 + 2) * phi
    }
}
