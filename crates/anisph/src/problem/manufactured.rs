//! Manufactured solutions: from a formula for $p$ and formulas for the entries of $M$, derive
//! the source $g = -\nabla\cdot(M\nabla p)$, the Dirichlet data and the exact velocity
//! $u = -M\nabla p$, all symbolically (exact to rounding).

use super::expr::Expr;

/// The exact solution of a manufactured problem, with its derived quantities.
#[derive(Clone, Debug)]
pub struct ManufacturedSolution<const D: usize> {
    /// $p$.
    pub pressure: Expr,
    /// $u_k = -\sum_l M_{kl} \partial_l p$.
    pub velocity: [Expr; D],
    /// $g = \nabla \cdot u = -\nabla\cdot(M\nabla p)$.
    pub source: Expr,
}

impl<const D: usize> ManufacturedSolution<D> {
    /// Derives velocity and source from `pressure` and the tensor entries `mobility`.
    pub fn new(pressure: Expr, mobility: &[[Expr; D]; D]) -> Self {
        let grad: [Expr; D] = std::array::from_fn(|l| pressure.derivative(l));
        let velocity: [Expr; D] = std::array::from_fn(|k| {
            Expr::sum((0..D).map(|l| Expr::product(mobility[k][l].clone(), grad[l].clone())))
                .negated()
        });
        let source = Expr::sum((0..D).map(|k| velocity[k].derivative(k)));
        Self {
            pressure,
            velocity,
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn e(s: &str) -> Expr {
        Expr::parse(s).unwrap()
    }

    #[test]
    fn deck_problem_with_rotated_tensor() {
        // p = sin(pi x) cosh(y) + x y^2, M constant: g = -(Mxx pxx + 2 Mxy pxy + Myy pyy)
        let m = [
            [e("13/16"), e("3*sqrt(3)/16")],
            [e("3*sqrt(3)/16"), e("7/16")],
        ];
        let s = ManufacturedSolution::<2>::new(e("sin(pi*x)*cosh(y) + x*y^2"), &m);
        let (mxx, mxy, myy) = (13.0 / 16.0, 3.0 * 3f64.sqrt() / 16.0, 7.0 / 16.0);
        for &(x, y) in &[(0.25f64, 0.5f64), (0.8, 0.3)] {
            let pxx = -PI * PI * (PI * x).sin() * y.cosh();
            let pxy = PI * (PI * x).cos() * y.sinh() + 2.0 * y;
            let pyy = (PI * x).sin() * y.cosh() + 2.0 * x;
            let g = -(mxx * pxx + 2.0 * mxy * pxy + myy * pyy);
            assert!((s.source.eval(&[x, y]) - g).abs() < 1e-13 * (1.0 + g.abs()));
            let px = PI * (PI * x).cos() * y.cosh() + y * y;
            let py = (PI * x).sin() * y.sinh() + 2.0 * x * y;
            assert!((s.velocity[0].eval(&[x, y]) + mxx * px + mxy * py).abs() < 1e-14);
            assert!((s.velocity[1].eval(&[x, y]) + mxy * px + myy * py).abs() < 1e-14);
        }
    }

    #[test]
    fn heterogeneous_scalar_mobility() {
        // M = k I, k = 1 + x, p = x^2 + y: g = -(k' p_x + k p_xx) = -(2x + 2(1+x)) = -(2 + 4x)
        let m = [[e("1 + x"), e("0")], [e("0"), e("1 + x")]];
        let s = ManufacturedSolution::<2>::new(e("x^2 + y"), &m);
        for &(x, y) in &[(0.1, 0.2), (0.7, 0.9)] {
            assert!((s.source.eval(&[x, y]) + (2.0 + 4.0 * x)).abs() < 1e-14);
        }
    }

    #[test]
    fn three_dimensional_case() {
        // p = sin(x) sinh(y) + z^2, M = diag(1, 0.5, 0.25):
        // g = -(-sin x sinh y + 0.5 sin x sinh y + 0.25*2) = 0.5 sin x sinh y - 0.5
        let m = [
            [e("1"), e("0"), e("0")],
            [e("0"), e("0.5"), e("0")],
            [e("0"), e("0"), e("0.25")],
        ];
        let s = ManufacturedSolution::<3>::new(e("sin(x)*sinh(y) + z^2"), &m);
        let (x, y, z) = (0.3f64, 0.6f64, 0.2f64);
        let g = 0.5 * x.sin() * y.sinh() - 0.5;
        assert!((s.source.eval(&[x, y, z]) - g).abs() < 1e-14);
        assert!((s.velocity[2].eval(&[x, y, z]) + 0.25 * 2.0 * z).abs() < 1e-15);
    }
}
