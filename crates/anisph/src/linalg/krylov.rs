//! Krylov solvers for $Ax = b$, right-preconditioned, each stopping on the true residual:
//! restarted GMRES(m) (Saad & Schultz 1986, Givens rotations), BiCGStab (van der Vorst 1992)
//! for non-symmetric systems, and CG for symmetric positive-definite ones. Each restarts from
//! the true residual when its recurrence met the tolerance and the true residual did not
//! ([`solve`]).

use super::base::{KrylovParams, LinearOperator, Preconditioner, SolveInfo};
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::time::Instant;

/// The Krylov methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum KrylovMethod {
    /// Restarted GMRES(m).
    Gmres,
    /// BiCGStab.
    Bicgstab,
    /// Conjugate gradients (symmetric positive-definite $A$ and preconditioner).
    Cg,
}

impl std::fmt::Display for KrylovMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl KrylovMethod {
    /// The name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            KrylovMethod::Gmres => "gmres",
            KrylovMethod::Bicgstab => "bicgstab",
            KrylovMethod::Cg => "cg",
        }
    }
}

/// Parallel over fixed chunks, summed in order: the same bits for any thread count.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    const CHUNK: usize = 8192;
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum())
        .collect();
    parts.iter().sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    y.par_iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
}

struct Outcome<'a> {
    name: &'a str,
    iterations: usize,
    history: Vec<f64>,
    setup_seconds: f64,
    started: Instant,
    tolerance: f64,
}

/// The solution and its record, or [`Error::NoConvergence`]: the true `residual` must meet the
/// tolerance, or come within [`SLACK`] of it where the restarts from the true residual stopped
/// (`drifted`).
fn finish(
    x: Vec<f64>,
    residual: f64,
    drifted: bool,
    o: Outcome<'_>,
) -> Result<(Vec<f64>, SolveInfo)> {
    let info = SolveInfo {
        solver: o.name.into(),
        iterations: o.iterations,
        residual,
        setup_seconds: o.setup_seconds,
        solve_seconds: o.started.elapsed().as_secs_f64(),
        history: o.history,
    };
    let limit = if drifted { SLACK } else { 1.0 } * o.tolerance;
    if residual.is_finite() && residual <= limit {
        Ok((x, info))
    } else {
        Err(Error::NoConvergence {
            iterations: o.iterations,
            residual,
        })
    }
}

/// How far above the tolerance a true residual is still accepted when the recurrence met the
/// tolerance and the restarts from the true residual no longer brought it down (what the
/// arithmetic attains near a tight tolerance).
const SLACK: f64 = 10.0;

/// Restarts after a cycle whose recurrence met the tolerance while the true residual did not.
const DRIFT_RESTARTS: usize = 3;

/// Solves with `method` and the preconditioner `m` (built in `setup_seconds`).
///
/// Each method's recurrence estimates the residual. When the estimate meets the tolerance,
/// the true residual $\|b - Ax\|/\|b\|$ is computed; if it does not meet it, the method
/// restarts from $x$ with the true residual, up to three times while the true residual keeps
/// falling. A true residual within 10× the tolerance after that is accepted (it is what the
/// arithmetic attains) and reported in [`SolveInfo::residual`]; at the iteration limit the
/// true residual must meet the tolerance itself.
///
/// # Errors
/// [`Error::NoConvergence`] with the iterations and the true residual reached;
/// [`Error::Solver`] for a breakdown.
pub fn solve(
    method: KrylovMethod,
    a: &dyn LinearOperator,
    b: &[f64],
    params: &KrylovParams,
    m: &dyn Preconditioner,
    setup_seconds: f64,
) -> Result<(Vec<f64>, SolveInfo)> {
    let t1 = Instant::now();
    let n = a.nrows();
    let nb = norm(b);
    let name = method.name();
    let outcome = |iterations, history| Outcome {
        name,
        iterations,
        history,
        setup_seconds,
        started: t1,
        tolerance: params.tolerance,
    };
    if nb == 0.0 {
        // x = 0 solves b = 0 exactly
        return finish(vec![0.0; n], 0.0, false, outcome(0, vec![0.0]));
    }
    let cycle = match method {
        KrylovMethod::Gmres => gmres_cycle,
        KrylovMethod::Bicgstab => bicgstab_cycle,
        KrylovMethod::Cg => cg_cycle,
    };
    let run = restarted(a, b, params, m, nb, cycle)?;
    finish(
        run.x,
        run.residual,
        run.drifted,
        outcome(run.iterations, run.history),
    )
}

/// A finished run: the iterate, the iterations, the recurrence's residual history, the
/// true relative residual of `x`, and whether the last cycle's recurrence met the tolerance
/// (so a true residual above it is drift, not too few iterations).
struct Run {
    x: Vec<f64>,
    iterations: usize,
    history: Vec<f64>,
    residual: f64,
    drifted: bool,
}

/// What every cycle of a solve shares: the matrix, the parameters, the preconditioner and
/// $\|b\|$.
#[derive(Clone, Copy)]
struct System<'a> {
    a: &'a dyn LinearOperator,
    p: &'a KrylovParams,
    m: &'a dyn Preconditioner,
    nb: f64,
}

/// Where one cycle starts: the iterate to improve (in place), its true residual $r = b - Ax$
/// and $\|r\|$, the iterations left, and the history to extend.
struct Cycle<'a> {
    x: &'a mut [f64],
    r: Vec<f64>,
    beta: f64,
    budget: usize,
    history: &'a mut Vec<f64>,
}

/// How a cycle ended: its iterations, and whether its recurrence met the tolerance.
type CycleEnd = (usize, bool);

/// Runs cycles of a method from $x = 0$, each from the true residual of the last, until the
/// true residual meets the tolerance, the iterations run out, or (after a cycle whose
/// recurrence met the tolerance) [`DRIFT_RESTARTS`] restarts have not got it there or the true
/// residual stopped falling.
fn restarted(
    a: &dyn LinearOperator,
    b: &[f64],
    p: &KrylovParams,
    m: &dyn Preconditioner,
    nb: f64,
    cycle: fn(System<'_>, Cycle<'_>) -> Result<CycleEnd>,
) -> Result<Run> {
    let system = System { a, p, m, nb };
    let mut x = vec![0.0; a.nrows()];
    let mut history = vec![1.0];
    let (mut iterations, mut drifts, mut met) = (0, 0, false);
    let mut at_last_drift = f64::INFINITY;
    loop {
        // from x = 0 the residual is b itself: no product before the first cycle
        let r: Vec<f64> = if iterations == 0 {
            b.to_vec()
        } else {
            let ax = a.apply(&x);
            b.par_iter().zip(&ax).map(|(b, a)| b - a).collect()
        };
        let beta = norm(&r);
        let residual = beta / nb;
        let mut stop = residual <= p.tolerance || iterations >= p.max_iterations;
        if met && !stop {
            // the recurrence met the tolerance, the true residual did not
            drifts += 1;
            stop = drifts > DRIFT_RESTARTS || residual >= at_last_drift;
            at_last_drift = residual;
        }
        if stop {
            return Ok(Run {
                x,
                iterations,
                history,
                residual,
                drifted: met,
            });
        }
        let done;
        (done, met) = cycle(
            system,
            Cycle {
                x: &mut x,
                r,
                beta,
                budget: p.max_iterations - iterations,
                history: &mut history,
            },
        )?;
        iterations += done;
    }
}

/// The check after every iteration: stops where an interrupt was requested, and at a NaN or
/// infinite residual (a failed preconditioner, an overflow) instead of iterating on to the
/// limit.
fn check_iteration(solver: &str, res: f64, it: usize) -> Result<()> {
    crate::error::check_interrupt()?;
    if res.is_finite() {
        return Ok(());
    }
    Err(Error::Solver {
        solver: solver.into(),
        message: format!("the residual became {res} at iteration {it} (a preconditioner failed or the values overflowed)"),
    })
}

/// One GMRES(m) cycle: at most `restart` steps from the given residual.
fn gmres_cycle(s: System<'_>, c: Cycle<'_>) -> Result<CycleEnd> {
    let System { a, p, m, nb } = s;
    let (x, r, beta, budget, history) = (c.x, c.r, c.beta, c.budget, c.history);
    let n = a.nrows();
    let restart = p.restart.max(1);
    let mut z = vec![0.0; n];
    let mut v: Vec<Vec<f64>> = vec![r.par_iter().map(|v| v / beta).collect()];
    let mut h = vec![vec![0.0; restart]; restart + 1];
    let (mut cs, mut sn) = (vec![0.0; restart], vec![0.0; restart]);
    let mut g = vec![0.0; restart + 1];
    g[0] = beta;
    let (mut k_done, mut met) = (0, false);
    for k in 0..restart.min(budget) {
        m.apply(&v[k], &mut z);
        let mut w = a.apply(&z);
        // modified Gram-Schmidt
        for (j, vj) in v.iter().enumerate() {
            h[j][k] = dot(&w, vj);
            axpy(&mut w, -h[j][k], vj);
        }
        let hk1 = norm(&w);
        h[k + 1][k] = hk1;
        for j in 0..k {
            let t = cs[j] * h[j][k] + sn[j] * h[j + 1][k];
            h[j + 1][k] = -sn[j] * h[j][k] + cs[j] * h[j + 1][k];
            h[j][k] = t;
        }
        let d = (h[k][k] * h[k][k] + h[k + 1][k] * h[k + 1][k]).sqrt();
        if d == 0.0 {
            return Err(Error::Solver {
                solver: "gmres".into(),
                message: format!("breakdown at iteration {}", history.len()),
            });
        }
        cs[k] = h[k][k] / d;
        sn[k] = h[k + 1][k] / d;
        h[k][k] = d;
        h[k + 1][k] = 0.0;
        g[k + 1] = -sn[k] * g[k];
        g[k] *= cs[k];
        k_done = k + 1;
        let res = g[k + 1].abs() / nb;
        history.push(res);
        check_iteration("gmres", res, history.len() - 1)?;
        met = res <= p.tolerance;
        if met || hk1 == 0.0 {
            break;
        }
        // the next basis vector is w itself, scaled in place (no second vector per step)
        w.par_iter_mut().for_each(|x| *x /= hk1);
        v.push(w);
    }
    // y = H^-1 g, x += M^-1 V y
    let mut y = vec![0.0; k_done];
    for i in (0..k_done).rev() {
        let s: f64 = (i + 1..k_done).map(|j| h[i][j] * y[j]).sum();
        y[i] = (g[i] - s) / h[i][i];
    }
    let mut u = vec![0.0; n];
    for (j, yj) in y.iter().enumerate() {
        axpy(&mut u, *yj, &v[j]);
    }
    m.apply(&u, &mut z);
    axpy(x, 1.0, &z);
    Ok((k_done, met))
}

/// BiCGStab from the given residual (its own shadow residual) until the recurrence meets the
/// tolerance or the budget runs out.
fn bicgstab_cycle(s: System<'_>, c: Cycle<'_>) -> Result<CycleEnd> {
    let System { a, p, m, nb } = s;
    let (x, mut r, budget, history) = (c.x, c.r, c.budget, c.history);
    let n = a.nrows();
    let r0 = r.clone();
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut v = vec![0.0; n];
    let mut pv = vec![0.0; n];
    let (mut ph, mut sh) = (vec![0.0; n], vec![0.0; n]);
    for it in 1..=budget {
        let rho_new = dot(&r0, &r);
        if rho_new == 0.0 || omega == 0.0 {
            return Err(Error::Solver {
                solver: "bicgstab".into(),
                message: format!("breakdown at iteration {}", history.len()),
            });
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        pv.par_iter_mut()
            .zip(r.par_iter().zip(&v))
            .for_each(|(p, (r, v))| *p = r + beta * (*p - omega * v));
        m.apply(&pv, &mut ph);
        v = a.apply(&ph);
        alpha = rho / dot(&r0, &v);
        let s: Vec<f64> = r.par_iter().zip(&v).map(|(r, v)| r - alpha * v).collect();
        m.apply(&s, &mut sh);
        let t = a.apply(&sh);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        axpy(x, alpha, &ph);
        axpy(x, omega, &sh);
        r.par_iter_mut()
            .zip(s.par_iter().zip(&t))
            .for_each(|(r, (s, t))| *r = s - omega * t);
        let res = norm(&r) / nb;
        history.push(res);
        check_iteration("bicgstab", res, history.len() - 1)?;
        if res <= p.tolerance {
            return Ok((it, true));
        }
    }
    Ok((budget, false))
}

/// CG from the given residual until the recurrence meets the tolerance or the budget runs
/// out.
fn cg_cycle(s: System<'_>, c: Cycle<'_>) -> Result<CycleEnd> {
    let System { a, p, m, nb } = s;
    let (x, mut r, budget, history) = (c.x, c.r, c.budget, c.history);
    let n = a.nrows();
    let mut z = vec![0.0; n];
    m.apply(&r, &mut z);
    let mut d = z.clone();
    let mut rz = dot(&r, &z);
    for it in 1..=budget {
        let q = a.apply(&d);
        let dq = dot(&d, &q);
        if dq <= 0.0 {
            return Err(Error::Solver {
                solver: "cg".into(),
                message: format!("d.Ad = {dq:.3e} <= 0 at iteration {}: the matrix is not symmetric positive definite (use gmres or bicgstab)", history.len()),
            });
        }
        let alpha = rz / dq;
        axpy(x, alpha, &d);
        axpy(&mut r, -alpha, &q);
        let res = norm(&r) / nb;
        history.push(res);
        check_iteration("cg", res, history.len() - 1)?;
        if res <= p.tolerance {
            return Ok((it, true));
        }
        m.apply(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        d.par_iter_mut()
            .zip(&z)
            .for_each(|(d, z)| *d = z + beta * *d);
    }
    Ok((budget, false))
}
