//! BiCGStab with a Jacobi preconditioner, for non-symmetric systems (van der Vorst 1992).
//!
//! A baseline iterative solver; the scalable preconditioners are issue "Solvers that scale".

use super::solver::relative_residual;
use super::{CsrMatrix, SolveInfo};
use crate::error::{Error, Result};
use std::time::Instant;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solves $Ax = b$ to relative residual `tolerance` within `max_iterations`.
///
/// # Errors
/// [`Error::NoConvergence`] with the iterations and the residual reached;
/// [`Error::Solver`] for a zero diagonal or a breakdown.
pub fn bicgstab(
    a: &CsrMatrix,
    b: &[f64],
    tolerance: f64,
    max_iterations: usize,
) -> Result<(Vec<f64>, SolveInfo)> {
    let t0 = Instant::now();
    let n = a.nrows();
    let mut inv_diag = Vec::with_capacity(n);
    for i in 0..n {
        let d = a.get(i, i);
        if d == 0.0 || !d.is_finite() {
            return Err(Error::Solver {
                solver: "bicgstab".into(),
                message: format!("zero diagonal in row {i}: Jacobi preconditioner undefined"),
            });
        }
        inv_diag.push(1.0 / d);
    }
    let setup_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let nb = dot(b, b).sqrt();
    let mut x = vec![0.0; n];
    if nb == 0.0 {
        return Ok((
            x,
            SolveInfo {
                solver: "bicgstab".into(),
                iterations: 0,
                residual: 0.0,
                setup_seconds,
                solve_seconds: 0.0,
            },
        ));
    }
    let mut r = b.to_vec();
    let r0 = r.clone();
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut v = vec![0.0; n];
    let mut p = vec![0.0; n];
    let mut res = 1.0;
    for it in 1..=max_iterations {
        let rho_new = dot(&r0, &r);
        if rho_new == 0.0 || omega == 0.0 {
            return Err(Error::Solver {
                solver: "bicgstab".into(),
                message: format!("breakdown at iteration {it}"),
            });
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        for i in 0..n {
            p[i] = r[i] + beta * (p[i] - omega * v[i]);
        }
        let ph: Vec<f64> = p.iter().zip(&inv_diag).map(|(a, d)| a * d).collect();
        v = a.mul_vec(&ph);
        alpha = rho / dot(&r0, &v);
        let s: Vec<f64> = r.iter().zip(&v).map(|(r, v)| r - alpha * v).collect();
        let sh: Vec<f64> = s.iter().zip(&inv_diag).map(|(a, d)| a * d).collect();
        let t = a.mul_vec(&sh);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        for i in 0..n {
            x[i] += alpha * ph[i] + omega * sh[i];
            r[i] = s[i] - omega * t[i];
        }
        res = dot(&r, &r).sqrt() / nb;
        if res <= tolerance {
            let residual = relative_residual(a, &x, b);
            return Ok((
                x,
                SolveInfo {
                    solver: "bicgstab".into(),
                    iterations: it,
                    residual,
                    setup_seconds,
                    solve_seconds: t1.elapsed().as_secs_f64(),
                },
            ));
        }
    }
    Err(Error::NoConvergence {
        iterations: max_iterations,
        residual: res,
    })
}
