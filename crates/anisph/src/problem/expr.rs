//! Formula strings in `x`, `y`, `z`: parsing (with error positions), evaluation and exact
//! symbolic differentiation.
//!
//! Grammar: `+ - * / ^` (power binds tightest and is right-associative; `-x^2 = -(x^2)`),
//! parentheses, numbers (`2`, `0.5`, `1e-3`), constants `pi` and `e`, and the functions
//! `sin cos tan exp log sqrt sinh cosh tanh abs step` (`log` is the natural logarithm;
//! `step` is the Heaviside function, 1/2 at 0, with derivative 0), and `min(a, b)`,
//! `max(a, b)` (written as $(a + b \mp |a - b|)/2$, so they differentiate as `abs` does).
//!
//! Derivatives are symbolic (a new [`Expr`] whose operands are shared with the formula, not
//! copied), so the manufactured source $g = -\nabla\cdot(M \nabla p)$ is exact to rounding;
//! [`Expr::compile`] evaluates each distinct subexpression once per point, and
//! [`Compiled::joint`] does so for several formulas together.

// The simplifying constructors use guards `z == 0.0`: clearer than float patterns.
#![allow(clippy::redundant_guards)]

use crate::error::{Error, Result};
use std::sync::Arc;

/// A unary function.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Func {
    Sin,
    Cos,
    Tan,
    Exp,
    Log,
    Sqrt,
    Sinh,
    Cosh,
    Tanh,
    Abs,
    /// Heaviside step: 1 for u > 0, 0 for u < 0, 1/2 at 0 (derivative 0).
    Step,
    /// `sign(u)`, produced by differentiating `abs`; not parseable.
    Sign,
}

impl Func {
    const NAMED: [(&'static str, Func); 11] = [
        ("sin", Func::Sin),
        ("cos", Func::Cos),
        ("tan", Func::Tan),
        ("exp", Func::Exp),
        ("log", Func::Log),
        ("sqrt", Func::Sqrt),
        ("sinh", Func::Sinh),
        ("cosh", Func::Cosh),
        ("tanh", Func::Tanh),
        ("abs", Func::Abs),
        ("step", Func::Step),
    ];

    fn apply(self, v: f64) -> f64 {
        match self {
            Func::Sin => v.sin(),
            Func::Cos => v.cos(),
            Func::Tan => v.tan(),
            Func::Exp => v.exp(),
            Func::Log => v.ln(),
            Func::Sqrt => v.sqrt(),
            Func::Sinh => v.sinh(),
            Func::Cosh => v.cosh(),
            Func::Tanh => v.tanh(),
            Func::Abs => v.abs(),
            Func::Step => {
                if v > 0.0 {
                    1.0
                } else if v < 0.0 {
                    0.0
                } else {
                    0.5
                }
            }
            Func::Sign => {
                if v > 0.0 {
                    1.0
                } else if v < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
        }
    }

    fn name(self) -> &'static str {
        Func::NAMED
            .iter()
            .find(|(_, f)| *f == self)
            .map(|(n, _)| *n)
            .unwrap_or("sign")
    }
}

/// An expression tree.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum Expr {
    Num(f64),
    /// Coordinate `0 = x`, `1 = y`, `2 = z`.
    Var(usize),
    Neg(Arc<Expr>),
    Add(Arc<Expr>, Arc<Expr>),
    Sub(Arc<Expr>, Arc<Expr>),
    Mul(Arc<Expr>, Arc<Expr>),
    Div(Arc<Expr>, Arc<Expr>),
    Pow(Arc<Expr>, Arc<Expr>),
    Call(Func, Arc<Expr>),
}

// Smart constructors with light simplification (keeps derivative trees small).
fn num(v: f64) -> Expr {
    Expr::Num(v)
}
fn neg(a: Expr) -> Expr {
    match a {
        Expr::Num(v) => num(-v),
        Expr::Neg(inner) => Arc::unwrap_or_clone(inner),
        a => Expr::Neg(Arc::new(a)),
    }
}
fn add(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Num(x), Expr::Num(y)) => num(x + y),
        (Expr::Num(z), b) if z == 0.0 => b,
        (a, Expr::Num(z)) if z == 0.0 => a,
        (a, Expr::Neg(b)) => sub(a, Arc::unwrap_or_clone(b)),
        (a, b) => Expr::Add(Arc::new(a), Arc::new(b)),
    }
}
fn sub(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Num(x), Expr::Num(y)) => num(x - y),
        (a, Expr::Num(z)) if z == 0.0 => a,
        (Expr::Num(z), b) if z == 0.0 => neg(b),
        (a, b) => Expr::Sub(Arc::new(a), Arc::new(b)),
    }
}
fn mul(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Num(x), Expr::Num(y)) => num(x * y),
        (Expr::Num(z), _) | (_, Expr::Num(z)) if z == 0.0 => num(0.0),
        (Expr::Num(o), b) if o == 1.0 => b,
        (a, Expr::Num(o)) if o == 1.0 => a,
        (Expr::Num(m), b) if m == -1.0 => neg(b),
        (a, Expr::Num(m)) if m == -1.0 => neg(a),
        (a, b) => Expr::Mul(Arc::new(a), Arc::new(b)),
    }
}
fn div(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Num(z), _) if z == 0.0 => num(0.0),
        (a, Expr::Num(o)) if o == 1.0 => a,
        (a, b) => Expr::Div(Arc::new(a), Arc::new(b)),
    }
}
fn pow(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (_, Expr::Num(z)) if z == 0.0 => num(1.0),
        (a, Expr::Num(o)) if o == 1.0 => a,
        (a, b) => Expr::Pow(Arc::new(a), Arc::new(b)),
    }
}
fn call(f: Func, a: Expr) -> Expr {
    Expr::Call(f, Arc::new(a))
}

impl Expr {
    /// Parses a formula.
    ///
    /// # Errors
    /// [`Error::Formula`] with the character position of the problem.
    pub fn parse(src: &str) -> Result<Expr> {
        let mut p = Parser {
            src,
            bytes: src.as_bytes(),
            pos: 0,
            nesting: 0,
        };
        p.skip_ws();
        if p.pos == p.bytes.len() {
            return Err(p.error("empty formula"));
        }
        let e = p.expr()?;
        p.skip_ws();
        if p.pos < p.bytes.len() {
            return Err(p.error(format!("unexpected `{}`", p.peek_char())));
        }
        let depth = e.depth();
        if depth > MAX_DEPTH {
            p.pos = 0;
            return Err(p.error(format!(
                "the formula is {depth} operations deep, more than {MAX_DEPTH}: split it, or write a long sum or product with fewer terms"
            )));
        }
        Ok(e)
    }

    /// Evaluates at a point (missing coordinates are 0).
    pub fn eval(&self, x: &[f64]) -> f64 {
        match self {
            Expr::Num(v) => *v,
            Expr::Var(k) => x.get(*k).copied().unwrap_or(0.0),
            Expr::Neg(a) => -a.eval(x),
            Expr::Add(a, b) => a.eval(x) + b.eval(x),
            Expr::Sub(a, b) => a.eval(x) - b.eval(x),
            Expr::Mul(a, b) => a.eval(x) * b.eval(x),
            Expr::Div(a, b) => a.eval(x) / b.eval(x),
            Expr::Pow(a, b) => {
                let base = a.eval(x);
                match **b {
                    Expr::Num(n) if n == n.trunc() && n.abs() < 64.0 => base.powi(n as i32),
                    _ => base.powf(b.eval(x)),
                }
            }
            Expr::Call(f, a) => f.apply(a.eval(x)),
        }
    }

    /// The depth of the tree of operations (1 for a number or a variable), counted without
    /// recursion.
    pub fn depth(&self) -> usize {
        let mut deepest = 0;
        let mut stack = vec![(self, 1)];
        while let Some((e, d)) = stack.pop() {
            deepest = deepest.max(d);
            match e {
                Expr::Num(_) | Expr::Var(_) => {}
                Expr::Neg(a) | Expr::Call(_, a) => stack.push((a, d + 1)),
                Expr::Add(a, b)
                | Expr::Sub(a, b)
                | Expr::Mul(a, b)
                | Expr::Div(a, b)
                | Expr::Pow(a, b) => {
                    stack.push((a, d + 1));
                    stack.push((b, d + 1));
                }
            }
        }
        deepest
    }

    /// The largest coordinate index used plus one (0 for a constant).
    pub fn dimension_used(&self) -> usize {
        match self {
            Expr::Num(_) => 0,
            Expr::Var(k) => k + 1,
            Expr::Neg(a) | Expr::Call(_, a) => a.dimension_used(),
            Expr::Add(a, b)
            | Expr::Sub(a, b)
            | Expr::Mul(a, b)
            | Expr::Div(a, b)
            | Expr::Pow(a, b) => a.dimension_used().max(b.dimension_used()),
        }
    }

    /// True if the expression contains `step` or `sign` (may jump).
    pub fn is_discontinuous(&self) -> bool {
        match self {
            Expr::Num(_) | Expr::Var(_) => false,
            Expr::Neg(a) => a.is_discontinuous(),
            Expr::Add(a, b)
            | Expr::Sub(a, b)
            | Expr::Mul(a, b)
            | Expr::Div(a, b)
            | Expr::Pow(a, b) => a.is_discontinuous() || b.is_discontinuous(),
            Expr::Call(f, a) => matches!(f, Func::Step | Func::Sign) || a.is_discontinuous(),
        }
    }

    /// True if the expression does not depend on the coordinates.
    pub fn is_constant(&self) -> bool {
        self.dimension_used() == 0
    }

    /// The partial derivative $\partial / \partial x_k$, symbolically. Subtrees that appear
    /// more than once (a derivative's operands are shared, not copied) are differentiated
    /// once, so the derivatives of a formula of depth d have O(d) new nodes, not O(d²).
    pub fn derivative(&self, k: usize) -> Expr {
        self.derivative_shared(k, &mut std::collections::HashMap::new())
    }

    fn derivative_shared(
        &self,
        k: usize,
        done: &mut std::collections::HashMap<*const Expr, Expr>,
    ) -> Expr {
        if let Some(d) = done.get(&(self as *const Expr)) {
            return d.clone();
        }
        let d = self.derivative_node(k, done);
        done.insert(self as *const Expr, d.clone());
        d
    }

    fn derivative_node(
        &self,
        k: usize,
        done: &mut std::collections::HashMap<*const Expr, Expr>,
    ) -> Expr {
        match self {
            Expr::Num(_) => num(0.0),
            Expr::Var(j) => num(if *j == k { 1.0 } else { 0.0 }),
            Expr::Neg(a) => neg(a.derivative_shared(k, done)),
            Expr::Add(a, b) => add(a.derivative_shared(k, done), b.derivative_shared(k, done)),
            Expr::Sub(a, b) => sub(a.derivative_shared(k, done), b.derivative_shared(k, done)),
            Expr::Mul(a, b) => add(
                mul(a.derivative_shared(k, done), (**b).clone()),
                mul((**a).clone(), b.derivative_shared(k, done)),
            ),
            Expr::Div(a, b) => {
                let (da, db) = (a.derivative_shared(k, done), b.derivative_shared(k, done));
                if db == num(0.0) {
                    div(da, (**b).clone())
                } else {
                    div(
                        sub(mul(da, (**b).clone()), mul((**a).clone(), db)),
                        pow((**b).clone(), num(2.0)),
                    )
                }
            }
            Expr::Pow(a, b) => {
                let da = a.derivative_shared(k, done);
                if b.is_constant() {
                    // d(u^c) = c u^(c-1) u'
                    let c = (**b).clone();
                    mul(mul(c.clone(), pow((**a).clone(), sub(c, num(1.0)))), da)
                } else {
                    // d(u^v) = u^v (v' ln u + v u'/u)
                    let db = b.derivative_shared(k, done);
                    mul(
                        self.clone(),
                        add(
                            mul(db, call(Func::Log, (**a).clone())),
                            div(mul((**b).clone(), da), (**a).clone()),
                        ),
                    )
                }
            }
            Expr::Call(f, a) => {
                let u = (**a).clone();
                let du = a.derivative_shared(k, done);
                if du == num(0.0) {
                    return num(0.0);
                }
                let outer = match f {
                    Func::Sin => call(Func::Cos, u),
                    Func::Cos => neg(call(Func::Sin, u)),
                    Func::Tan => div(num(1.0), pow(call(Func::Cos, u), num(2.0))),
                    Func::Exp => call(Func::Exp, u),
                    Func::Log => div(num(1.0), u),
                    Func::Sqrt => div(num(0.5), call(Func::Sqrt, u)),
                    Func::Sinh => call(Func::Cosh, u),
                    Func::Cosh => call(Func::Sinh, u),
                    Func::Tanh => sub(num(1.0), pow(call(Func::Tanh, u), num(2.0))),
                    Func::Abs => call(Func::Sign, u),
                    Func::Sign | Func::Step => return num(0.0),
                };
                mul(outer, du)
            }
        }
    }

    /// $\sum$ of expressions.
    pub fn sum(terms: impl IntoIterator<Item = Expr>) -> Expr {
        terms.into_iter().fold(num(0.0), add)
    }

    /// Product of two expressions (simplifying).
    pub fn product(a: Expr, b: Expr) -> Expr {
        mul(a, b)
    }

    /// Negation (simplifying).
    pub fn negated(self) -> Expr {
        neg(self)
    }
}

/// One step of a [`Compiled`] expression; operands are earlier steps.
#[derive(Clone, Copy, Debug)]
enum Op {
    Num(f64),
    Var(usize),
    Neg(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Powi(u32, i32),
    Powf(u32, u32),
    Call(Func, u32),
}

impl Op {
    /// The step's value, given the values of the earlier steps.
    fn apply(self, v: &[f64], x: &[f64]) -> f64 {
        match self {
            Op::Num(c) => c,
            Op::Var(k) => x.get(k).copied().unwrap_or(0.0),
            Op::Neg(a) => -v[a as usize],
            Op::Add(a, b) => v[a as usize] + v[b as usize],
            Op::Sub(a, b) => v[a as usize] - v[b as usize],
            Op::Mul(a, b) => v[a as usize] * v[b as usize],
            Op::Div(a, b) => v[a as usize] / v[b as usize],
            Op::Powi(a, n) => v[a as usize].powi(n),
            Op::Powf(a, b) => v[a as usize].powf(v[b as usize]),
            Op::Call(f, a) => f.apply(v[a as usize]),
        }
    }

    /// The earlier steps the step reads.
    fn operands(self) -> [Option<u32>; 2] {
        match self {
            Op::Num(_) | Op::Var(_) => [None, None],
            Op::Neg(a) | Op::Powi(a, _) | Op::Call(_, a) => [Some(a), None],
            Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) | Op::Powf(a, b) => {
                [Some(a), Some(b)]
            }
        }
    }

    /// The step with each operand `a` replaced by `f(a)`.
    fn remapped(self, f: impl Fn(u32) -> u32) -> Op {
        match self {
            Op::Num(_) | Op::Var(_) => self,
            Op::Neg(a) => Op::Neg(f(a)),
            Op::Add(a, b) => Op::Add(f(a), f(b)),
            Op::Sub(a, b) => Op::Sub(f(a), f(b)),
            Op::Mul(a, b) => Op::Mul(f(a), f(b)),
            Op::Div(a, b) => Op::Div(f(a), f(b)),
            Op::Powi(a, n) => Op::Powi(f(a), n),
            Op::Powf(a, b) => Op::Powf(f(a), f(b)),
            Op::Call(g, a) => Op::Call(g, f(a)),
        }
    }

    /// A key equal for two steps exactly when they compute the same value (numbers by their
    /// bits), for merging equal steps.
    fn key(self) -> (u8, u64, u64) {
        match self {
            Op::Num(c) => (0, c.to_bits(), 0),
            Op::Var(k) => (1, k as u64, 0),
            Op::Neg(a) => (2, a.into(), 0),
            Op::Add(a, b) => (3, a.into(), b.into()),
            Op::Sub(a, b) => (4, a.into(), b.into()),
            Op::Mul(a, b) => (5, a.into(), b.into()),
            Op::Div(a, b) => (6, a.into(), b.into()),
            Op::Powi(a, n) => (7, a.into(), n as u64),
            Op::Powf(a, b) => (8, a.into(), b.into()),
            Op::Call(f, a) => (9 + f as u8, a.into(), 0),
        }
    }
}

/// An expression compiled for evaluation at many points: each distinct computation once (a
/// subtree that derivatives share, or two equal subtrees such as the `sin(pi*x)` a derived
/// source repeats, is evaluated once per point), operations on numbers only done at compile
/// time, operands before their uses. Gives the same bits as [`Expr::eval`]: every step is
/// the same floating-point operation on the same operands.
///
/// One program may compute several expressions ([`Compiled::joint`]): a manufactured
/// solution's pressure, velocity and source share their `sin`, `cosh`, ... calls.
#[derive(Clone, Debug)]
pub struct Compiled {
    ops: Vec<Op>,
    /// The step that gives each expression's value.
    outputs: Vec<u32>,
}

/// The steps compiled so far, with the index of each distinct node and step.
#[derive(Default)]
struct Compiler {
    ops: Vec<Op>,
    /// Each step's value where it is a number (0 elsewhere, never read there).
    numbers: Vec<f64>,
    by_node: std::collections::HashMap<*const Expr, u32>,
    by_key: std::collections::HashMap<(u8, u64, u64), u32>,
}

impl Expr {
    /// Compiles the expression ([`Compiled`]).
    pub fn compile(&self) -> Compiled {
        Compiled::joint(&[self])
    }
}

impl Compiler {
    fn node(&mut self, e: &Expr) -> u32 {
        if let Some(&k) = self.by_node.get(&(e as *const Expr)) {
            return k;
        }
        let op = match e {
            Expr::Num(v) => Op::Num(*v),
            Expr::Var(k) => Op::Var(*k),
            Expr::Neg(a) => Op::Neg(self.node(a)),
            Expr::Add(a, b) => Op::Add(self.node(a), self.node(b)),
            Expr::Sub(a, b) => Op::Sub(self.node(a), self.node(b)),
            Expr::Mul(a, b) => Op::Mul(self.node(a), self.node(b)),
            Expr::Div(a, b) => Op::Div(self.node(a), self.node(b)),
            Expr::Pow(a, b) => match **b {
                Expr::Num(n) if n == n.trunc() && n.abs() < 64.0 => {
                    Op::Powi(self.node(a), n as i32)
                }
                _ => Op::Powf(self.node(a), self.node(b)),
            },
            Expr::Call(f, a) => Op::Call(*f, self.node(a)),
        };
        let k = self.push(self.folded(op));
        self.by_node.insert(e as *const Expr, k);
        k
    }

    /// A step whose operands are all numbers, replaced by its value.
    fn folded(&self, op: Op) -> Op {
        let number = |a: Option<u32>| a.is_none_or(|a| matches!(self.ops[a as usize], Op::Num(_)));
        match op {
            Op::Num(_) | Op::Var(_) => op,
            _ if op.operands().into_iter().all(number) => Op::Num(op.apply(&self.numbers, &[])),
            _ => op,
        }
    }

    /// The index of `op`: an equal earlier step's, or a new one's.
    fn push(&mut self, op: Op) -> u32 {
        *self.by_key.entry(op.key()).or_insert_with(|| {
            self.ops.push(op);
            self.numbers.push(if let Op::Num(c) = op { c } else { 0.0 });
            (self.ops.len() - 1) as u32
        })
    }
}

impl Compiled {
    /// One program for several expressions, each distinct step once among all of them.
    pub fn joint(exprs: &[&Expr]) -> Compiled {
        let mut c = Compiler::default();
        let outputs = exprs.iter().map(|e| c.node(e)).collect();
        Compiled {
            ops: c.ops,
            outputs,
        }
        .without_unused_steps()
    }

    /// The program without the steps no output reads (the operands of folded numbers).
    fn without_unused_steps(self) -> Compiled {
        let mut used = vec![false; self.ops.len()];
        for &o in &self.outputs {
            used[o as usize] = true;
        }
        for k in (0..self.ops.len()).rev() {
            if used[k] {
                for a in self.ops[k].operands().into_iter().flatten() {
                    used[a as usize] = true;
                }
            }
        }
        let mut index = vec![0u32; self.ops.len()];
        let mut ops = Vec::new();
        for (k, op) in self.ops.iter().enumerate().filter(|&(k, _)| used[k]) {
            index[k] = ops.len() as u32;
            ops.push(op.remapped(|a| index[a as usize]));
        }
        let outputs = self.outputs.iter().map(|&o| index[o as usize]).collect();
        Compiled { ops, outputs }
    }

    /// Evaluates (the first expression) at a point (missing coordinates are 0), as
    /// [`Expr::eval`] does.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.eval_in(x, &mut Vec::with_capacity(self.ops.len()))
    }

    /// [`Compiled::eval`] with the steps' values kept in `values` (no allocation once it has
    /// grown).
    pub fn eval_in(&self, x: &[f64], values: &mut Vec<f64>) -> f64 {
        self.run(x, values);
        values[self.outputs[0] as usize]
    }

    /// Every expression's value at `x` into `out` (one per expression), the steps' values
    /// kept in `values`.
    pub fn eval_all_in(&self, x: &[f64], values: &mut Vec<f64>, out: &mut [f64]) {
        self.run(x, values);
        for (r, &o) in out.iter_mut().zip(&self.outputs) {
            *r = values[o as usize];
        }
    }

    /// Every step's value at `x` into `values`.
    fn run(&self, x: &[f64], values: &mut Vec<f64>) {
        values.clear();
        for op in &self.ops {
            let r = op.apply(values, x);
            values.push(r);
        }
    }

    /// Every expression's values at every point, one column per expression, in parallel
    /// (the same bits as evaluating each expression alone).
    pub fn columns_at<const D: usize>(&self, points: &[[f64; D]]) -> Vec<Vec<f64>> {
        use rayon::prelude::*;
        let k = self.outputs.len();
        let mut rows = vec![0.0; points.len() * k];
        rows.par_chunks_mut(k.max(1))
            .zip(points)
            .for_each_init(Vec::new, |values, (row, p)| {
                self.eval_all_in(p, values, row)
            });
        (0..k)
            .into_par_iter()
            .map(|j| rows.iter().skip(j).step_by(k).copied().collect())
            .collect()
    }

    /// Steps of the evaluation (distinct computations, numbers folded).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// True for an empty program (never: every expression has a node).
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }
}

impl std::fmt::Display for Expr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Expr::Num(v) => write!(f, "{v}"),
            Expr::Var(k) => write!(f, "{}", ["x", "y", "z"].get(*k).unwrap_or(&"?")),
            Expr::Neg(a) => write!(f, "(-{a})"),
            Expr::Add(a, b) => write!(f, "({a} + {b})"),
            Expr::Sub(a, b) => write!(f, "({a} - {b})"),
            Expr::Mul(a, b) => write!(f, "({a}*{b})"),
            Expr::Div(a, b) => write!(f, "({a}/{b})"),
            Expr::Pow(a, b) => write!(f, "({a}^{b})"),
            Expr::Call(func, a) => write!(f, "{}({a})", func.name()),
        }
    }
}

struct Parser<'a> {
    src: &'a str,
    bytes: &'a [u8],
    pos: usize,
    /// Parentheses, signs and powers open at `pos` (the parser's recursion).
    nesting: usize,
}

/// The deepest nesting of parentheses, signs and powers a formula may have.
pub const MAX_NESTING: usize = 256;

/// The deepest tree of operations a formula may have (a sum of many terms is as deep as it is
/// long): evaluation and differentiation recurse over it, and its derivatives are deeper still.
pub const MAX_DEPTH: usize = 1000;

impl Parser<'_> {
    fn error(&self, message: impl Into<String>) -> Error {
        Error::Formula {
            formula: self.src.to_string(),
            position: self.pos,
            message: message.into(),
        }
    }
    fn skip_ws(&mut self) {
        while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
    }
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }
    fn peek_char(&self) -> char {
        self.src[self.pos..].chars().next().unwrap_or(' ')
    }
    fn eat(&mut self, c: u8) -> bool {
        self.skip_ws();
        if self.peek() == Some(c) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn expr(&mut self) -> Result<Expr> {
        let mut lhs = self.term()?;
        loop {
            if self.eat(b'+') {
                lhs = Expr::Add(Arc::new(lhs), Arc::new(self.term()?));
            } else if self.eat(b'-') {
                lhs = Expr::Sub(Arc::new(lhs), Arc::new(self.term()?));
            } else {
                return Ok(lhs);
            }
        }
    }

    fn term(&mut self) -> Result<Expr> {
        let mut lhs = self.unary()?;
        loop {
            if self.eat(b'*') {
                lhs = Expr::Mul(Arc::new(lhs), Arc::new(self.unary()?));
            } else if self.eat(b'/') {
                lhs = Expr::Div(Arc::new(lhs), Arc::new(self.unary()?));
            } else {
                return Ok(lhs);
            }
        }
    }

    fn unary(&mut self) -> Result<Expr> {
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            return Err(self.error(format!(
                "nested more than {MAX_NESTING} levels deep (parentheses, signs, powers)"
            )));
        }
        let e = if self.eat(b'-') {
            self.unary().map(|a| Expr::Neg(Arc::new(a)))
        } else if self.eat(b'+') {
            self.unary()
        } else {
            self.power()
        };
        self.nesting -= 1;
        e
    }

    fn power(&mut self) -> Result<Expr> {
        let base = self.atom()?;
        if self.eat(b'^') {
            let exp = self.unary()?;
            return Ok(Expr::Pow(Arc::new(base), Arc::new(exp)));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Expr> {
        self.skip_ws();
        let start = self.pos;
        match self.peek() {
            None => Err(self.error("formula ends where a value was expected")),
            Some(b'(') => {
                self.pos += 1;
                let e = self.expr()?;
                if !self.eat(b')') {
                    return Err(self.error("missing `)`"));
                }
                Ok(e)
            }
            Some(c) if c.is_ascii_digit() || c == b'.' => {
                while matches!(self.peek(), Some(c) if c.is_ascii_digit() || c == b'.') {
                    self.pos += 1;
                }
                if matches!(self.peek(), Some(b'e' | b'E')) {
                    let save = self.pos;
                    self.pos += 1;
                    if matches!(self.peek(), Some(b'+' | b'-')) {
                        self.pos += 1;
                    }
                    if matches!(self.peek(), Some(c) if c.is_ascii_digit()) {
                        while matches!(self.peek(), Some(c) if c.is_ascii_digit()) {
                            self.pos += 1;
                        }
                    } else {
                        self.pos = save;
                    }
                }
                let text = &self.src[start..self.pos];
                text.parse::<f64>()
                    .map(Expr::Num)
                    .map_err(|_| Error::Formula {
                        formula: self.src.to_string(),
                        position: start,
                        message: format!("`{text}` is not a number"),
                    })
            }
            Some(c) if c.is_ascii_alphabetic() || c == b'_' => {
                while matches!(self.peek(), Some(c) if c.is_ascii_alphanumeric() || c == b'_') {
                    self.pos += 1;
                }
                let name = &self.src[start..self.pos];
                match name {
                    "x" => return Ok(Expr::Var(0)),
                    "y" => return Ok(Expr::Var(1)),
                    "z" => return Ok(Expr::Var(2)),
                    "pi" => return Ok(Expr::Num(std::f64::consts::PI)),
                    "e" => return Ok(Expr::Num(std::f64::consts::E)),
                    "min" | "max" => return self.extremum(name == "max"),
                    _ => {}
                }
                let Some(&(_, f)) = Func::NAMED.iter().find(|(n, _)| *n == name) else {
                    return Err(Error::Formula {
                        formula: self.src.to_string(),
                        position: start,
                        message: format!(
                            "unknown name `{name}` (variables x y z; constants pi e; functions sin cos tan exp log sqrt sinh cosh tanh abs step min max)"
                        ),
                    });
                };
                if !self.eat(b'(') {
                    return Err(self.error(format!("function `{name}` needs `(`")));
                }
                let arg = self.expr()?;
                if !self.eat(b')') {
                    return Err(self.error("missing `)`"));
                }
                Ok(Expr::Call(f, Arc::new(arg)))
            }
            Some(_) => Err(self.error(format!("unexpected `{}`", self.peek_char()))),
        }
    }

    /// The arguments `(a, b)` of `min` or `max` (the name just read), as
    /// $(a + b \mp |a - b|)/2$: continuous, with the derivative of the larger (smaller)
    /// argument away from ties.
    fn extremum(&mut self, larger: bool) -> Result<Expr> {
        let name = if larger { "max" } else { "min" };
        if !self.eat(b'(') {
            return Err(self.error(format!("function `{name}` needs `(`")));
        }
        let a = self.expr()?;
        if !self.eat(b',') {
            return Err(self.error(format!("`{name}` takes two arguments: `{name}(a, b)`")));
        }
        let b = self.expr()?;
        if !self.eat(b')') {
            return Err(self.error("missing `)`"));
        }
        let spread = call(Func::Abs, sub(a.clone(), b.clone()));
        let sum = add(a, b);
        let twice = if larger {
            add(sum, spread)
        } else {
            sub(sum, spread)
        };
        Ok(mul(num(0.5), twice))
    }
}

#[cfg(test)]
mod tests {
    /// `min` and `max` of two arguments: values, their derivatives away from the tie, and the
    /// errors of a call with one argument.
    #[test]
    fn min_and_max_take_two_arguments_and_differentiate_piecewise() {
        let e = Expr::parse("min(x^2, 1 - y) + 2*max(x, y)").unwrap();
        for p in [[0.3, 0.9], [0.8, 0.1], [-0.5, 0.25]] {
            let (x, y) = (p[0], p[1]);
            let want = f64::min(x * x, 1.0 - y) + 2.0 * f64::max(x, y);
            assert!((e.eval(&p) - want).abs() < 1e-15, "{p:?}");
            let dx = if x * x < 1.0 - y { 2.0 * x } else { 0.0 } + if x > y { 2.0 } else { 0.0 };
            assert!((e.derivative(0).eval(&p) - dx).abs() < 1e-14, "{p:?}");
        }
        assert!(!e.is_discontinuous());
        for bad in ["min(x)", "max(x, y", "min x"] {
            let err = Expr::parse(bad).unwrap_err().to_string();
            assert!(
                err.contains("min") || err.contains("max") || err.contains(")"),
                "{bad}: {err}"
            );
        }
        assert!(Expr::parse("min(x)")
            .unwrap_err()
            .to_string()
            .contains("`min` takes two arguments"));
    }

    #[test]
    fn deep_formulas_are_errors_not_stack_overflows() {
        let parens = format!("{}x{}", "(".repeat(10_000), ")".repeat(10_000));
        let minus = format!("{}x", "-".repeat(100_000));
        let tower = vec!["x"; 20_000].join("^");
        let long_sum = vec!["x"; 5000].join(" + ");
        for (name, src) in [("parens", parens), ("minus", minus), ("tower", tower)] {
            let e = Expr::parse(&src).unwrap_err().to_string();
            assert!(e.contains("nested more than 256"), "{name}: {e}");
        }
        let e = Expr::parse(&long_sum).unwrap_err().to_string();
        assert!(e.contains("operations deep"), "{e}");
        // a depth-200 Horner polynomial is a formula users write: it parses
        let mut horner = String::from("1");
        for k in 0..200 {
            horner = format!("({horner})*x + {}", k % 7);
        }
        assert!(Expr::parse(&horner).is_ok());
    }

    #[test]
    fn derivatives_share_their_operands_and_compile_to_the_same_values() {
        // the derived source of a depth-d formula needs second derivatives: copied subtrees made
        // them O(d^3) nodes (60 s for a depth-200 Horner polynomial at n = 60); shared, the
        // compiled program of the second derivative has O(d) distinct steps
        for d in [50usize, 100, 200] {
            let mut horner = String::from("1");
            for k in 0..d {
                horner = format!("({horner})*x + {}", k % 7);
            }
            let e = Expr::parse(&horner).unwrap();
            let second = e.derivative(0).derivative(0);
            let program = second.compile();
            assert!(program.len() < 25 * d, "depth {d}: {} steps", program.len());
            // the tree walk visits every use of a shared node: O(d^3), so only for small d
            if d <= 50 {
                for x in [0.0, 0.3, -0.7, 0.99] {
                    assert_eq!(program.eval(&[x]).to_bits(), second.eval(&[x]).to_bits());
                }
            }
        }
        let e = Expr::parse("sin(x*y)^2 + exp(y/(1 + x^2))^x - sqrt(abs(x) + 1)").unwrap();
        for k in 0..2 {
            let d = e.derivative(k);
            for p in [[0.2, 0.4], [-1.3, 0.7]] {
                assert_eq!(d.compile().eval(&p).to_bits(), d.eval(&p).to_bits());
            }
        }
    }

    #[test]
    fn a_joint_program_computes_each_distinct_call_once_with_the_same_bits() {
        // the deck's manufactured solution: p, u = -M grad p and g = div u share four calls,
        // sin(pi x), cos(pi x), cosh(y), sinh(y); the tensor's numbers fold at compile time
        let p = Expr::parse("sin(pi*x)*cosh(y) + x*y^2").unwrap();
        let m = [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]
            .map(|row| row.map(|s| Expr::parse(s).unwrap()));
        let ex = crate::problem::ManufacturedSolution::<2>::new(p, &m);
        let exprs = [&ex.pressure, &ex.velocity[0], &ex.velocity[1], &ex.source];
        let program = Compiled::joint(&exprs);
        let calls = program
            .ops
            .iter()
            .filter(|op| matches!(op, Op::Call(..)))
            .count();
        assert_eq!(calls, 4, "{:?}", program.ops);
        let alone: usize = exprs.iter().map(|e| e.compile().len()).sum();
        assert!(
            program.len() < alone,
            "{} steps joint, {alone} apart",
            program.len()
        );
        let points = [[0.1, 0.2], [0.73, 0.05], [0.5, 0.99]];
        let columns = program.columns_at(&points);
        for (e, column) in exprs.iter().zip(&columns) {
            for (x, v) in points.iter().zip(column) {
                assert_eq!(v.to_bits(), e.eval(x).to_bits());
            }
        }
        assert_eq!(
            program.eval(&points[1]).to_bits(),
            ex.pressure.eval(&points[1]).to_bits()
        );
        let numbers = Expr::parse("3*sqrt(3)/16 + cos(pi)^2").unwrap().compile();
        assert_eq!(numbers.len(), 1, "{:?}", numbers.ops);
        assert_eq!(
            numbers.eval(&[]).to_bits(),
            (3.0 * 3f64.sqrt() / 16.0 + 1.0).to_bits()
        );
    }

    use super::*;

    fn ev(s: &str, x: &[f64]) -> f64 {
        Expr::parse(s).unwrap().eval(x)
    }

    #[test]
    fn precedence_and_associativity() {
        assert_eq!(ev("1 + 2*3", &[]), 7.0);
        assert_eq!(ev("-2^2", &[]), -4.0);
        assert_eq!(ev("2^3^2", &[]), 512.0);
        assert_eq!(ev("2^-1", &[]), 0.5);
        assert_eq!(ev("(1+2)*3", &[]), 9.0);
        assert_eq!(ev("8/4/2", &[]), 1.0);
        assert_eq!(ev("1 - 2 - 3", &[]), -4.0);
        assert_eq!(ev("1.5e-3*1E3", &[]), 1.5);
        assert!((ev("13/16", &[]) - 0.8125).abs() < 1e-16);
        assert!((ev("3*sqrt(3)/16", &[]) - 3.0 * 3f64.sqrt() / 16.0).abs() < 1e-16);
        assert!(
            (ev("sin(pi*x)*cosh(y) + x*y^2", &[0.3, 0.7])
                - ((std::f64::consts::PI * 0.3).sin() * 0.7f64.cosh() + 0.3 * 0.49))
                .abs()
                < 1e-15
        );
        assert!((ev("log(e)", &[]) - 1.0).abs() < 1e-15);
        assert_eq!(ev("step(x - 0.5)", &[0.7]), 1.0);
        assert_eq!(ev("step(x - 0.5)", &[0.2]), 0.0);
        assert_eq!(
            Expr::parse("step(x)").unwrap().derivative(0),
            Expr::Num(0.0)
        );
    }

    #[test]
    fn errors_name_the_position() {
        let e = Expr::parse("sin(x) + * 2").unwrap_err().to_string();
        assert!(e.contains("character 10"), "{e}");
        let e = Expr::parse("foo(x)").unwrap_err().to_string();
        assert!(
            e.contains("unknown name `foo`") && e.contains("character 1"),
            "{e}"
        );
        let e = Expr::parse("(x + 1").unwrap_err().to_string();
        assert!(e.contains("missing `)`"), "{e}");
        let e = Expr::parse("x y").unwrap_err().to_string();
        assert!(
            e.contains("unexpected `y`") && e.contains("character 3"),
            "{e}"
        );
        assert!(Expr::parse("").is_err());
        assert!(Expr::parse("1..2").is_err());
        assert!(Expr::parse("sin x").is_err());
    }

    /// Hand-derived derivatives of the deck's exact solution and of a heterogeneous tensor entry.
    #[test]
    fn derivatives_match_hand_derivations() {
        use std::f64::consts::PI;
        let p = Expr::parse("sin(pi*x)*cosh(y) + x*y^2").unwrap();
        for &(x, y) in &[(0.3f64, 0.7f64), (0.9, 0.1), (0.0, 1.0)] {
            let pt = [x, y];
            let px = PI * (PI * x).cos() * y.cosh() + y * y;
            let py = (PI * x).sin() * y.sinh() + 2.0 * x * y;
            let pxx = -PI * PI * (PI * x).sin() * y.cosh();
            let pxy = PI * (PI * x).cos() * y.sinh() + 2.0 * y;
            let pyy = (PI * x).sin() * y.cosh() + 2.0 * x;
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * (1.0 + b.abs());
            assert!(close(p.derivative(0).eval(&pt), px));
            assert!(close(p.derivative(1).eval(&pt), py));
            assert!(close(p.derivative(0).derivative(0).eval(&pt), pxx));
            assert!(close(p.derivative(0).derivative(1).eval(&pt), pxy));
            assert!(close(p.derivative(1).derivative(0).eval(&pt), pxy));
            assert!(close(p.derivative(1).derivative(1).eval(&pt), pyy));
        }
        let k = Expr::parse("1 + 0.5*sin(2*x + y)").unwrap();
        let pt = [0.2, 0.4];
        assert!((k.derivative(0).eval(&pt) - (0.8f64).cos()).abs() < 1e-15);
        assert!((k.derivative(1).eval(&pt) - 0.5 * (0.8f64).cos()).abs() < 1e-15);
    }

    #[test]
    fn derivative_rules_against_finite_differences() {
        let fs = [
            "tan(x*y)",
            "exp(-x^2)*log(1+y)",
            "sqrt(1 + x^2 + y^2)",
            "sinh(x)/cosh(y)",
            "tanh(x - y)",
            "abs(x - 0.3)*y",
            "x^y",
            "(x+2)^(1/3)",
            "-z*x + z^2",
        ];
        let pt = [0.7, 0.45, 0.2];
        for f in fs {
            let e = Expr::parse(f).unwrap();
            for k in 0..3 {
                let h = 1e-6;
                let mut a = pt;
                let mut b = pt;
                a[k] += h;
                b[k] -= h;
                let fd = (e.eval(&a) - e.eval(&b)) / (2.0 * h);
                let an = e.derivative(k).eval(&pt);
                assert!(
                    (fd - an).abs() < 1e-7 * (1.0 + an.abs()),
                    "{f} d{k}: {fd} vs {an}"
                );
            }
        }
    }

    #[test]
    fn dimension_and_constants() {
        assert!(Expr::parse("3*sqrt(3)/16").unwrap().is_constant());
        assert_eq!(Expr::parse("x + z").unwrap().dimension_used(), 3);
        assert_eq!(Expr::parse("y").unwrap().dimension_used(), 2);
    }
}
