//! Smoothing kernels: the trait [`Kernel`] and the configuration enum [`KernelKind`].
//!
//! Every kernel is radial with compact support `support() * h`. Besides the value $W$ and
//! the radial derivative $W'$, the schemes use the non-negative weight
//! $F(r) = -W'(r)/r$, which is finite at $r = 0$ (docs/method.md §2).

mod cubic_spline;
mod wendland;

pub use cubic_spline::CubicSpline;
pub use wendland::WendlandC2;

use crate::error::{Error, Result};

/// A radial smoothing kernel in `D` dimensions.
pub trait Kernel: Sync + Send {
    /// Support radius in units of $h$.
    fn support(&self) -> f64;
    /// $W(r, h)$.
    fn value<const D: usize>(&self, r: f64, h: f64) -> f64;
    /// $\partial W / \partial r$.
    fn derivative<const D: usize>(&self, r: f64, h: f64) -> f64;
    /// $F(r) = -W'(r)/r \ge 0$, finite at $r = 0$.
    fn weight<const D: usize>(&self, r: f64, h: f64) -> f64;
    /// Gradient $\nabla W(x) = W'(|x|)\, x/|x|$ (zero at the origin).
    fn gradient<const D: usize>(&self, x: &[f64; D], h: f64) -> [f64; D] {
        let f = self.weight::<D>(crate::geometry::norm(x), h);
        std::array::from_fn(|k| -f * x[k])
    }
}

/// The kernels anisph offers, as named in case files and on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelKind {
    /// The deck's cubic B-spline (default).
    #[default]
    CubicSpline,
    /// Wendland's $C^2$ kernel.
    WendlandC2,
}

/// The range of $\kappa = h/\Delta x$ the schemes were measured on (docs/distortion.md: 1.3 and
/// 1.6; the deck: 1.3).
pub const KAPPA_MEASURED: std::ops::RangeInclusive<f64> = 1.0..=2.5;

/// A warning for a $\kappa$ outside [`KAPPA_MEASURED`], naming what to expect.
pub fn kappa_warning(kappa: f64) -> Option<String> {
    if KAPPA_MEASURED.contains(&kappa) {
        return None;
    }
    let why = if kappa < *KAPPA_MEASURED.start() {
        "the support then holds few neighbours, and a jittered particle may have too few to span the space"
    } else {
        "the support then spans many spacings, the error is dominated by smoothing and the system grows as kappa^D"
    };
    Some(format!(
        "kappa = {kappa} is outside [{}, {}], the range the schemes were measured on: {why}",
        KAPPA_MEASURED.start(),
        KAPPA_MEASURED.end()
    ))
}

impl KernelKind {
    /// All kernels, in the order `anisph` lists them.
    pub const ALL: [KernelKind; 2] = [KernelKind::CubicSpline, KernelKind::WendlandC2];

    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            KernelKind::CubicSpline => "cubic-spline",
            KernelKind::WendlandC2 => "wendland-c2",
        }
    }
}

impl std::fmt::Display for KernelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for KernelKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                Error::parameter(
                    "kernel",
                    format!("unknown kernel `{s}` (expected cubic-spline or wendland-c2)"),
                )
            })
    }
}

impl Kernel for KernelKind {
    #[inline]
    fn support(&self) -> f64 {
        match self {
            KernelKind::CubicSpline => CubicSpline.support(),
            KernelKind::WendlandC2 => WendlandC2.support(),
        }
    }
    #[inline]
    fn value<const D: usize>(&self, r: f64, h: f64) -> f64 {
        match self {
            KernelKind::CubicSpline => CubicSpline.value::<D>(r, h),
            KernelKind::WendlandC2 => WendlandC2.value::<D>(r, h),
        }
    }
    #[inline]
    fn derivative<const D: usize>(&self, r: f64, h: f64) -> f64 {
        match self {
            KernelKind::CubicSpline => CubicSpline.derivative::<D>(r, h),
            KernelKind::WendlandC2 => WendlandC2.derivative::<D>(r, h),
        }
    }
    #[inline]
    fn weight<const D: usize>(&self, r: f64, h: f64) -> f64 {
        match self {
            KernelKind::CubicSpline => CubicSpline.weight::<D>(r, h),
            KernelKind::WendlandC2 => WendlandC2.weight::<D>(r, h),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// $\int_{\mathbb{R}^D} g(|x|)\,dx$ by composite Simpson on the radius (break at q = 1).
    fn radial_integral<const D: usize>(g: impl Fn(f64) -> f64, rmax: f64) -> f64 {
        let shell = |r: f64| match D {
            1 => 2.0,
            2 => 2.0 * std::f64::consts::PI * r,
            _ => 4.0 * std::f64::consts::PI * r * r,
        };
        let simpson = |a: f64, b: f64| {
            let n = 2000;
            let dr = (b - a) / n as f64;
            let mut s = 0.0;
            for i in 0..=n {
                let r = a + i as f64 * dr;
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                s += w * g(r) * shell(r);
            }
            s * dr / 3.0
        };
        let mid = rmax / 2.0;
        simpson(0.0, mid) + simpson(mid, rmax)
    }

    fn check_moments<const D: usize>(k: KernelKind) {
        let h = 0.37;
        let rmax = k.support() * h;
        let w = radial_integral::<D>(|r| k.value::<D>(r, h), rmax);
        assert!((w - 1.0).abs() < 1e-10, "{k} D={D}: int W = {w}");
        // int F x x^T = I  <=>  (1/D) int F r^2 = 1
        let m = radial_integral::<D>(|r| k.weight::<D>(r, h) * r * r, rmax) / D as f64;
        assert!((m - 1.0).abs() < 1e-10, "{k} D={D}: int F x x^T = {m} I");
    }

    #[test]
    fn kernels_are_normalised_and_have_unit_second_moment() {
        for k in KernelKind::ALL {
            check_moments::<1>(k);
            check_moments::<2>(k);
            check_moments::<3>(k);
        }
    }

    fn check_derivative<const D: usize>(k: KernelKind) {
        let h = 0.5;
        for i in 1..200 {
            let r = i as f64 * 0.01 * h;
            let d = 1e-6 * h;
            let fd = (k.value::<D>(r + d, h) - k.value::<D>(r - d, h)) / (2.0 * d);
            let an = k.derivative::<D>(r, h);
            assert!(
                (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                "{k} r={r}: {fd} vs {an}"
            );
            let f = k.weight::<D>(r, h);
            assert!(f >= 0.0 && (f + an / r).abs() < 1e-12 * (1.0 + f));
        }
        assert_eq!(k.value::<D>(k.support() * h, h), 0.0);
        assert_eq!(k.value::<D>(3.0 * h, h), 0.0);
        assert!(k.weight::<D>(0.0, h).is_finite() && k.weight::<D>(0.0, h) > 0.0);
    }

    #[test]
    fn derivative_matches_finite_differences_and_weight_is_nonnegative() {
        for k in KernelKind::ALL {
            check_derivative::<1>(k);
            check_derivative::<2>(k);
            check_derivative::<3>(k);
        }
    }

    #[test]
    fn gradient_is_odd() {
        for k in KernelKind::ALL {
            let x = [0.3, -0.2, 0.55];
            let g = k.gradient::<3>(&x, 0.5);
            let gm = k.gradient::<3>(&[-0.3, 0.2, -0.55], 0.5);
            for c in 0..3 {
                assert_eq!(g[c], -gm[c]);
            }
            // points from the centre outwards with negative slope: g . x < 0
            assert!(crate::geometry::dot(&g, &x) < 0.0);
        }
    }

    #[test]
    fn deck_normalisation_constants() {
        use std::f64::consts::PI;
        // W(0) = Xi / h^D * f(0), f(0) = 1
        assert!((CubicSpline.value::<1>(0.0, 1.0) - 2.0 / 3.0).abs() < 1e-15);
        assert!((CubicSpline.value::<2>(0.0, 1.0) - 10.0 / (7.0 * PI)).abs() < 1e-15);
        assert!((CubicSpline.value::<3>(0.0, 1.0) - 1.0 / PI).abs() < 1e-15);
    }

    #[test]
    fn parses_names() {
        assert_eq!(
            "wendland-c2".parse::<KernelKind>().unwrap(),
            KernelKind::WendlandC2
        );
        assert!("gauss".parse::<KernelKind>().is_err());
    }
}
