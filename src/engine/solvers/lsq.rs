//! Generic nonlinear least squares: a Levenberg–Marquardt solver in scaled
//! variables, with finite-difference Jacobians evaluated in parallel. It
//! knows nothing of rockets: the problem is a [`LeastSquaresProblem`] (a
//! sum of squares of residuals, given in independent blocks), the solver is
//! [`levenberg_marquardt`], and progress and cancellation go through an
//! [`LsqObserver`].
//!
//! The method (Marquardt 1963, with Moré's 1978 diagonal scaling and
//! Nielsen's 1999 damping update, as described by Madsen, Nielsen and
//! Tingleff, *Methods for non-linear least squares problems*, 2004):
//! - the unknowns are scaled, z = x / scale, so that a unit change of every
//!   z_j matters about as much (for a fit, the scale is its initial step);
//! - the cost is F(z) = |r(z)|^2, the plain sum of squares of all residuals;
//! - the Jacobian J of r in z comes from forward or central differences
//!   with step `fd_step` in z; all its points, and all blocks at each point,
//!   are evaluated at once on `threads` worker threads;
//! - each iteration solves the damped Gauss–Newton problem
//!   min |r + J d|^2 + lambda |D^(1/2) d|^2 by Householder QR of the stacked
//!   matrix [J; sqrt(lambda D)] (never forming J^T J, so the conditioning
//!   is not squared), where D_jj is the largest (J^T J)_jj seen so far;
//! - the trial point z + d is accepted when the gain ratio
//!   rho = (F(z) - F(z + d)) / (F(z) - |r + J d|^2) is positive; then
//!   lambda *= max(1/3, 1 - (2 rho - 1)^3) and the Jacobian is rebuilt;
//!   otherwise (or when the trial has no value) lambda *= nu, nu *= 2.
//!
//! Stopping (checked in this order; every rule but the last three counts as
//! converged, see [`LsqStatus::converged`]):
//! - [`LsqStatus::CostFloor`]: F <= `cost_tolerance` (a zero-residual
//!   problem solved);
//! - [`LsqStatus::Gradient`]: max_j |(J^T r)_j| <= `gtol` (a stationary
//!   point, in scaled variables);
//! - [`LsqStatus::CostReduction`]: an accepted step whose actual and
//!   predicted relative reductions of F are both <= `ftol` (MINPACK's
//!   test: the model says no step can do better);
//! - [`LsqStatus::SmallStep`]: a step (accepted or not) with
//!   |d| <= `xtol` (|z| + `xtol`) (MINPACK's test on the scaled point);
//! - [`LsqStatus::MaxIterations`], [`LsqStatus::NoProgress`] (the damping
//!   grew past 1e16 without an acceptable step), [`LsqStatus::Cancelled`];
//!   and [`LsqStatus::InfeasibleStart`] when the start has no value.
//!
//! Results do not depend on the number of threads: every residual is a
//! pure function of its point, and results are assembled by index.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A least-squares problem: minimise the sum of squares of its residuals.
///
/// The residuals come in independent blocks (for a fit: one per case), so
/// that a solver can evaluate blocks and points on several threads.
pub trait LeastSquaresProblem: Sync {
    /// Number of residual blocks.
    fn blocks(&self) -> usize;
    /// Number of residuals of block `block` (fixed).
    fn residual_count(&self, block: usize) -> usize;
    /// Write the residuals of `block` at the (unscaled) point `x` into
    /// `out` (length [`LeastSquaresProblem::residual_count`]); return
    /// `false` where no value exists (a failed evaluation). Non-finite
    /// residuals count as no value.
    fn block_residuals(&self, block: usize, x: &[f64], out: &mut [f64]) -> bool;
}

/// How the Jacobian is differenced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Differences {
    /// (r(z + h e_j) - r(z)) / h: n extra points per Jacobian; error O(h).
    Forward,
    /// (r(z + h e_j) - r(z - h e_j)) / 2h: 2n points; error O(h^2).
    Central,
}

/// Settings of [`levenberg_marquardt`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqSettings {
    /// Most iterations (trial steps, accepted or not). At least 1.
    pub max_iterations: u32,
    /// Relative reduction test on an accepted step (>= 0).
    pub ftol: f64,
    /// Relative step test in scaled variables (>= 0).
    pub xtol: f64,
    /// Gradient test, max |J^T r| in scaled variables (>= 0).
    pub gtol: f64,
    /// Absolute cost floor (>= 0).
    pub cost_tolerance: f64,
    /// Jacobian differences.
    pub differences: Differences,
    /// Difference step in scaled variables (> 0).
    pub fd_step: f64,
    /// Initial damping lambda_0 relative to D (>= 0; 0 makes the first step
    /// a pure Gauss–Newton step).
    pub initial_damping: f64,
    /// Worker threads for the evaluations (>= 1; 1 evaluates inline).
    pub threads: usize,
}

impl Default for LsqSettings {
    /// 100 iterations, ftol 1e-10, xtol 1e-10, gtol 0 (off), cost floor 0,
    /// central differences with step 1e-4, lambda_0 1e-3, one thread.
    fn default() -> Self {
        LsqSettings {
            max_iterations: 100,
            ftol: 1e-10,
            xtol: 1e-10,
            gtol: 0.0,
            cost_tolerance: 0.0,
            differences: Differences::Central,
            fd_step: 1e-4,
            initial_damping: 1e-3,
            threads: 1,
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LsqStatus {
    /// F <= cost_tolerance.
    CostFloor,
    /// max |J^T r| <= gtol.
    Gradient,
    /// Actual and predicted relative reductions both <= ftol.
    CostReduction,
    /// The scaled step fell to xtol relative to the point.
    SmallStep,
    /// `max_iterations` trial steps were made.
    MaxIterations,
    /// The damping grew past its limit without a step lowering the cost.
    NoProgress,
    /// The start point has no value; nothing else was evaluated.
    InfeasibleStart,
    /// The observer asked to stop.
    Cancelled,
}

impl LsqStatus {
    /// True for the convergence tests (cost floor, gradient, cost
    /// reduction, small step).
    pub fn converged(self) -> bool {
        matches!(
            self,
            LsqStatus::CostFloor
                | LsqStatus::Gradient
                | LsqStatus::CostReduction
                | LsqStatus::SmallStep
        )
    }

    /// A short name (`cost_reduction`, `max_iterations`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            LsqStatus::CostFloor => "cost_floor",
            LsqStatus::Gradient => "gradient",
            LsqStatus::CostReduction => "cost_reduction",
            LsqStatus::SmallStep => "small_step",
            LsqStatus::MaxIterations => "max_iterations",
            LsqStatus::NoProgress => "no_progress",
            LsqStatus::InfeasibleStart => "infeasible_start",
            LsqStatus::Cancelled => "cancelled",
        }
    }
}

/// Progress after one trial step, handed to an [`LsqObserver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqReport<'a> {
    /// The iteration just made, counted from 1.
    pub iteration: u32,
    /// The current point (unscaled; the trial point if it was accepted).
    pub x: &'a [f64],
    /// The cost F at `x`.
    pub cost: f64,
    /// Whether the trial step was accepted.
    pub accepted: bool,
    /// The gain ratio of the trial (NaN when the trial had no value).
    pub gain_ratio: f64,
    /// The damping for the next step.
    pub damping: f64,
    /// Points evaluated so far (every block at each).
    pub evaluations: u64,
    /// Block evaluations so far.
    pub block_evaluations: u64,
}

/// Receives progress once per iteration and may cancel the solve.
/// Implemented for every `FnMut(&LsqReport) -> ControlFlow<()>` closure.
pub trait LsqObserver {
    /// Return [`ControlFlow::Break`] to stop with [`LsqStatus::Cancelled`].
    fn on_iteration(&mut self, report: &LsqReport<'_>) -> ControlFlow<()>;
}

impl<F> LsqObserver for F
where
    F: FnMut(&LsqReport<'_>) -> ControlFlow<()>,
{
    fn on_iteration(&mut self, report: &LsqReport<'_>) -> ControlFlow<()> {
        self(report)
    }
}

/// The result of a solve, whatever its status.
#[derive(Debug, Clone, PartialEq)]
pub struct LsqOutcome {
    /// Why it ended.
    pub status: LsqStatus,
    /// Best point (unscaled).
    pub x: Vec<f64>,
    /// Cost F = |r|^2 there.
    pub cost: f64,
    /// The stacked residuals there (blocks in order).
    pub residuals: Vec<f64>,
    /// Trial steps made.
    pub iterations: u32,
    /// Trial steps accepted.
    pub accepted_steps: u32,
    /// Jacobians built.
    pub jacobians: u32,
    /// Points evaluated (start, trials and difference points).
    pub evaluations: u64,
    /// Block evaluations (points times blocks).
    pub block_evaluations: u64,
}

/// Invalid input to [`levenberg_marquardt`]; each names the field and rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LsqError {
    /// `x0` is empty.
    #[error("x0: must have at least one component")]
    EmptyStart,
    /// `x0` and `scale` differ in length.
    #[error("scale: length must equal x0's length {expected}, got {got}")]
    ScaleLength {
        /// Length of x0.
        expected: usize,
        /// Length of scale.
        got: usize,
    },
    /// A start component is not finite.
    #[error("x0[{index}]: must be finite, got {value}")]
    NonFiniteStart {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// A scale is zero or not finite.
    #[error("scale[{index}]: must be finite and non-zero, got {value}")]
    BadScale {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The problem has no residuals.
    #[error("problem: has no residuals")]
    NoResiduals,
    /// A setting out of range.
    #[error("settings.{field}: {rule}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// The rule it broke.
        rule: &'static str,
    },
}

/// Largest damping before the solve gives up ([`LsqStatus::NoProgress`]).
const MAX_DAMPING: f64 = 1e16;

fn validate(x0: &[f64], scale: &[f64], s: &LsqSettings, m: usize) -> Result<(), LsqError> {
    if x0.is_empty() {
        return Err(LsqError::EmptyStart);
    }
    if scale.len() != x0.len() {
        return Err(LsqError::ScaleLength {
            expected: x0.len(),
            got: scale.len(),
        });
    }
    if let Some((index, &value)) = x0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(LsqError::NonFiniteStart { index, value });
    }
    if let Some((index, &value)) = scale
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v == 0.0)
    {
        return Err(LsqError::BadScale { index, value });
    }
    if m == 0 {
        return Err(LsqError::NoResiduals);
    }
    let nonneg = |field, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(LsqError::Setting {
                field,
                rule: "must be finite and >= 0",
            })
        }
    };
    nonneg("ftol", s.ftol)?;
    nonneg("xtol", s.xtol)?;
    nonneg("gtol", s.gtol)?;
    nonneg("cost_tolerance", s.cost_tolerance)?;
    nonneg("initial_damping", s.initial_damping)?;
    if !(s.fd_step.is_finite() && s.fd_step > 0.0) {
        return Err(LsqError::Setting {
            field: "fd_step",
            rule: "must be finite and > 0",
        });
    }
    if s.max_iterations == 0 {
        return Err(LsqError::Setting {
            field: "max_iterations",
            rule: "must be at least 1",
        });
    }
    if s.threads == 0 {
        return Err(LsqError::Setting {
            field: "threads",
            rule: "must be at least 1",
        });
    }
    Ok(())
}

/// Evaluates a problem at many points, every (point, block) pair on the
/// worker threads.
struct Evaluator<'a, P: ?Sized> {
    problem: &'a P,
    scale: &'a [f64],
    /// Offset of each block's residuals in the stacked vector, and the total.
    offsets: Vec<usize>,
    m: usize,
    threads: usize,
    evaluations: u64,
    block_evaluations: u64,
}

impl<P: LeastSquaresProblem + ?Sized> Evaluator<'_, P> {
    /// The stacked residuals at each scaled point (`None` where a block has
    /// no value).
    fn eval(&mut self, points_z: &[Vec<f64>]) -> Vec<Option<Vec<f64>>> {
        let nb = self.offsets.len();
        let xs: Vec<Vec<f64>> = points_z
            .iter()
            .map(|z| z.iter().zip(self.scale).map(|(z, s)| z * s).collect())
            .collect();
        let items = xs.len() * nb;
        self.evaluations += xs.len() as u64;
        self.block_evaluations += items as u64;
        let problem = self.problem;
        let offsets = &self.offsets;
        let m = self.m;
        let one = |item: usize| -> (usize, Option<Vec<f64>>) {
            let (p, b) = (item / nb, item % nb);
            let len = offsets.get(b + 1).copied().unwrap_or(m) - offsets[b];
            let mut out = vec![0.0; len];
            let ok =
                problem.block_residuals(b, &xs[p], &mut out) && out.iter().all(|v| v.is_finite());
            (item, ok.then_some(out))
        };
        let mut results: Vec<Option<Vec<f64>>> = vec![None; items];
        let workers = self.threads.min(items);
        if workers <= 1 {
            for (item, r) in results.iter_mut().enumerate() {
                *r = one(item).1;
            }
        } else {
            let next = AtomicUsize::new(0);
            let work = || {
                let mut done = Vec::new();
                loop {
                    let item = next.fetch_add(1, Ordering::Relaxed);
                    if item >= items {
                        break done;
                    }
                    done.push(one(item));
                }
            };
            let parts: Vec<Vec<(usize, Option<Vec<f64>>)>> = std::thread::scope(|scope| {
                let handles: Vec<_> = (1..workers).map(|_| scope.spawn(work)).collect();
                let mut parts = vec![work()];
                for h in handles {
                    match h.join() {
                        Ok(p) => parts.push(p),
                        // A panic in the problem is a bug: let it through.
                        Err(e) => std::panic::resume_unwind(e),
                    }
                }
                parts
            });
            for (item, r) in parts.into_iter().flatten() {
                results[item] = r;
            }
        }
        results
            .chunks(nb)
            .map(|blocks| {
                let mut stacked = Vec::with_capacity(m);
                for b in blocks {
                    stacked.extend_from_slice(b.as_ref()?);
                }
                Some(stacked)
            })
            .collect()
    }
}

/// The stacked residuals of `problem` at `x` (blocks in order), its blocks
/// evaluated on `threads` worker threads; `None` where a block has no
/// value. For solvers that want only the cost (e.g. Powell on |r|^2).
pub fn evaluate_residuals<P: LeastSquaresProblem + ?Sized>(
    problem: &P,
    x: &[f64],
    threads: usize,
) -> Option<Vec<f64>> {
    let nb = problem.blocks();
    let mut offsets = Vec::with_capacity(nb);
    let mut m = 0;
    for b in 0..nb {
        offsets.push(m);
        m += problem.residual_count(b);
    }
    if nb == 0 {
        return Some(Vec::new());
    }
    let ones = vec![1.0; x.len()];
    let mut ev = Evaluator {
        problem,
        scale: &ones,
        offsets,
        m,
        threads: threads.max(1),
        evaluations: 0,
        block_evaluations: 0,
    };
    ev.eval(&[x.to_vec()]).pop().flatten()
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

fn norm(v: &[f64]) -> f64 {
    sum_sq(v).sqrt()
}

/// A dense m x n matrix, column-major.
#[derive(Debug, Clone)]
struct Matrix {
    rows: usize,
    cols: usize,
    a: Vec<f64>,
}

impl Matrix {
    fn zeros(rows: usize, cols: usize) -> Matrix {
        Matrix {
            rows,
            cols,
            a: vec![0.0; rows * cols],
        }
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.a[j * self.rows + i]
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        self.a[j * self.rows + i] = v;
    }
    fn col(&self, j: usize) -> &[f64] {
        &self.a[j * self.rows..(j + 1) * self.rows]
    }
}

/// min |A d - b| by Householder QR (A has at least as many rows as
/// columns); `None` when A is rank-deficient to working precision.
fn qr_least_squares(mut a: Matrix, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let (m, n) = (a.rows, a.cols);
    let scale = a.a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return None;
    }
    let mut diag = vec![0.0; n];
    for k in 0..n {
        let col = &a.a[k * m..(k + 1) * m];
        let sigma = norm(&col[k..]);
        if sigma == 0.0 {
            return None;
        }
        // Reflect x = col[k..] onto alpha e_1, alpha of the opposite sign
        // to x_0 (no cancellation in v_0 = x_0 - alpha).
        let alpha = if col[k] > 0.0 { -sigma } else { sigma };
        let mut v: Vec<f64> = col[k..].to_vec();
        v[0] -= alpha;
        let vv = sum_sq(&v);
        diag[k] = alpha;
        for j in k + 1..n {
            let c = &mut a.a[j * m..(j + 1) * m];
            let dot: f64 = v.iter().zip(&c[k..]).map(|(p, q)| p * q).sum();
            let f = 2.0 * dot / vv;
            for (ci, vi) in c[k..].iter_mut().zip(&v) {
                *ci -= f * vi;
            }
        }
        let dot: f64 = v.iter().zip(&b[k..]).map(|(p, q)| p * q).sum();
        let f = 2.0 * dot / vv;
        for (bi, vi) in b[k..].iter_mut().zip(&v) {
            *bi -= f * vi;
        }
    }
    if diag.iter().any(|d| d.abs() <= 1e-14 * scale) {
        return None;
    }
    // Back-substitution on R (diagonal in `diag`, above it in `a`).
    let mut d = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = b[i];
        for (j, dj) in d.iter().enumerate().skip(i + 1) {
            s -= a.at(i, j) * dj;
        }
        d[i] = s / diag[i];
    }
    d.iter().all(|v| v.is_finite()).then_some(d)
}

/// The Jacobian of r in scaled variables at z (r0 = r(z)); `None` when a
/// difference point has no value.
fn jacobian<P: LeastSquaresProblem + ?Sized>(
    ev: &mut Evaluator<'_, P>,
    z: &[f64],
    r0: &[f64],
    s: &LsqSettings,
) -> Option<Matrix> {
    let n = z.len();
    let h = s.fd_step;
    let mut points = Vec::new();
    for j in 0..n {
        let mut p = z.to_vec();
        p[j] += h;
        points.push(p);
        if s.differences == Differences::Central {
            let mut q = z.to_vec();
            q[j] -= h;
            points.push(q);
        }
    }
    let values = ev.eval(&points);
    let mut jac = Matrix::zeros(r0.len(), n);
    for j in 0..n {
        match s.differences {
            Differences::Forward => {
                let rp = values[j].as_ref()?;
                for i in 0..r0.len() {
                    jac.set(i, j, (rp[i] - r0[i]) / h);
                }
            }
            Differences::Central => {
                let rp = values[2 * j].as_ref()?;
                let rm = values[2 * j + 1].as_ref()?;
                for i in 0..r0.len() {
                    jac.set(i, j, (rp[i] - rm[i]) / (2.0 * h));
                }
            }
        }
    }
    Some(jac)
}

/// Minimise |r(x)|^2 from `x0` in the variables z = x / `scale` (see the
/// module documentation for the method and the stopping rules).
///
/// Returns `Err` only for invalid input; every solve, whatever its
/// [`LsqStatus`], is an `Ok` outcome.
pub fn levenberg_marquardt<P, O>(
    problem: &P,
    x0: &[f64],
    scale: &[f64],
    settings: &LsqSettings,
    observer: &mut O,
) -> Result<LsqOutcome, LsqError>
where
    P: LeastSquaresProblem + ?Sized,
    O: LsqObserver + ?Sized,
{
    let nb = problem.blocks();
    let mut offsets = Vec::with_capacity(nb);
    let mut m = 0;
    for b in 0..nb {
        offsets.push(m);
        m += problem.residual_count(b);
    }
    validate(x0, scale, settings, m)?;
    let n = x0.len();
    let mut ev = Evaluator {
        problem,
        scale,
        offsets,
        m,
        threads: settings.threads,
        evaluations: 0,
        block_evaluations: 0,
    };
    let unscale = |z: &[f64]| -> Vec<f64> { z.iter().zip(scale).map(|(z, s)| z * s).collect() };
    let mut z: Vec<f64> = x0.iter().zip(scale).map(|(x, s)| x / s).collect();
    let mut outcome = LsqOutcome {
        status: LsqStatus::InfeasibleStart,
        x: x0.to_vec(),
        cost: f64::INFINITY,
        residuals: Vec::new(),
        iterations: 0,
        accepted_steps: 0,
        jacobians: 0,
        evaluations: 0,
        block_evaluations: 0,
    };
    let finish = |mut o: LsqOutcome, ev: &Evaluator<'_, P>, status| {
        o.status = status;
        o.evaluations = ev.evaluations;
        o.block_evaluations = ev.block_evaluations;
        Ok(o)
    };
    let Some(mut r) = ev.eval(std::slice::from_ref(&z)).pop().flatten() else {
        return finish(outcome, &ev, LsqStatus::InfeasibleStart);
    };
    let mut f = sum_sq(&r);
    outcome.cost = f;
    outcome.residuals.clone_from(&r);
    let mut jac_opt = jacobian(&mut ev, &z, &r, settings);
    outcome.jacobians = 1;
    let mut diag_scale: Vec<f64> = vec![0.0; n];
    let mut lambda = settings.initial_damping;
    let mut nu = 2.0;
    loop {
        let Some(jac) = jac_opt.as_ref() else {
            // A difference point had no value: nothing to step along.
            return finish(outcome, &ev, LsqStatus::NoProgress);
        };
        if f <= settings.cost_tolerance {
            return finish(outcome, &ev, LsqStatus::CostFloor);
        }
        // g = J^T r and D = running max of diag(J^T J).
        let g: Vec<f64> = (0..n)
            .map(|j| jac.col(j).iter().zip(&r).map(|(a, b)| a * b).sum())
            .collect();
        for (j, d) in diag_scale.iter_mut().enumerate() {
            *d = (*d).max(sum_sq(jac.col(j)));
        }
        let g_max = g.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        if g_max <= settings.gtol {
            return finish(outcome, &ev, LsqStatus::Gradient);
        }
        if outcome.iterations >= settings.max_iterations {
            return finish(outcome, &ev, LsqStatus::MaxIterations);
        }
        outcome.iterations += 1;
        let d_floor = 1e-12 * diag_scale.iter().fold(0.0f64, |s, v| s.max(*v));
        let step = damped_step(jac, &r, &diag_scale, d_floor, lambda);
        let z_norm = norm(&z);
        let (accepted, ratio, small) = match step {
            None => (false, f64::NAN, false),
            Some(d) => {
                let small = norm(&d) <= settings.xtol * (z_norm + settings.xtol);
                let zt: Vec<f64> = z.iter().zip(&d).map(|(a, b)| a + b).collect();
                // Predicted reduction |J d|^2 + 2 lambda d^T D d (>= 0 at
                // the damped solution; no cancellation).
                let jd: Vec<f64> = (0..jac.rows)
                    .map(|i| (0..n).map(|j| jac.at(i, j) * d[j]).sum())
                    .collect();
                let dtd: f64 = d
                    .iter()
                    .zip(&diag_scale)
                    .map(|(dj, sj)| sj.max(d_floor) * dj * dj)
                    .sum();
                let predicted = sum_sq(&jd) + 2.0 * lambda * dtd;
                match ev.eval(std::slice::from_ref(&zt)).pop().flatten() {
                    Some(rt) => {
                        let ft = sum_sq(&rt);
                        let actual = f - ft;
                        let rho = if predicted > 0.0 {
                            actual / predicted
                        } else {
                            f64::NAN
                        };
                        if actual > 0.0 && rho > 0.0 {
                            let reduction_small =
                                actual <= settings.ftol * f && predicted <= settings.ftol * f;
                            z = zt;
                            r = rt;
                            f = ft;
                            outcome.x = unscale(&z);
                            outcome.cost = f;
                            outcome.residuals.clone_from(&r);
                            outcome.accepted_steps += 1;
                            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                            nu = 2.0;
                            if reduction_small {
                                let report = report_of(&outcome, &ev, true, rho, lambda);
                                if observer.on_iteration(&report).is_break() {
                                    return finish(outcome, &ev, LsqStatus::Cancelled);
                                }
                                return finish(outcome, &ev, LsqStatus::CostReduction);
                            }
                            (true, rho, small)
                        } else {
                            (false, rho, small)
                        }
                    }
                    None => (false, f64::NAN, small),
                }
            }
        };
        if !accepted {
            // A zero damping cannot grow: start it at the default scale.
            lambda = if lambda > 0.0 { lambda * nu } else { 1e-3 };
            nu *= 2.0;
        }
        let report = report_of(&outcome, &ev, accepted, ratio, lambda);
        if observer.on_iteration(&report).is_break() {
            return finish(outcome, &ev, LsqStatus::Cancelled);
        }
        if small {
            return finish(outcome, &ev, LsqStatus::SmallStep);
        }
        if !accepted && lambda > MAX_DAMPING {
            return finish(outcome, &ev, LsqStatus::NoProgress);
        }
        if accepted {
            jac_opt = jacobian(&mut ev, &z, &r, settings);
            outcome.jacobians += 1;
        }
    }
}

fn report_of<'a, P: ?Sized>(
    o: &'a LsqOutcome,
    ev: &Evaluator<'_, P>,
    accepted: bool,
    gain_ratio: f64,
    damping: f64,
) -> LsqReport<'a> {
    LsqReport {
        iteration: o.iterations,
        x: &o.x,
        cost: o.cost,
        accepted,
        gain_ratio,
        damping,
        evaluations: ev.evaluations,
        block_evaluations: ev.block_evaluations,
    }
}

/// The damped Gauss–Newton step: min |r + J d|^2 + lambda sum D_j d_j^2,
/// as the least-squares solution of [J; sqrt(lambda D)] d = [-r; 0].
fn damped_step(
    jac: &Matrix,
    r: &[f64],
    diag_scale: &[f64],
    d_floor: f64,
    lambda: f64,
) -> Option<Vec<f64>> {
    let (m, n) = (jac.rows, jac.cols);
    let rows = if lambda > 0.0 { m + n } else { m };
    if rows < n {
        return None;
    }
    let mut a = Matrix::zeros(rows, n);
    for (j, dj) in diag_scale.iter().enumerate() {
        for i in 0..m {
            a.set(i, j, jac.at(i, j));
        }
        if lambda > 0.0 {
            a.set(m + j, j, (lambda * dj.max(d_floor)).sqrt());
        }
    }
    let mut b = vec![0.0; rows];
    for (bi, ri) in b.iter_mut().zip(r) {
        *bi = -ri;
    }
    qr_least_squares(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A problem from a closure over x giving all residuals (one block).
    struct Fn1<F>(usize, F);

    impl<F: Fn(&[f64]) -> Option<Vec<f64>> + Sync> LeastSquaresProblem for Fn1<F> {
        fn blocks(&self) -> usize {
            1
        }
        fn residual_count(&self, _block: usize) -> usize {
            self.0
        }
        fn block_residuals(&self, _block: usize, x: &[f64], out: &mut [f64]) -> bool {
            match (self.1)(x) {
                Some(r) => {
                    out.copy_from_slice(&r);
                    true
                }
                None => false,
            }
        }
    }

    fn quiet() -> impl FnMut(&LsqReport<'_>) -> ControlFlow<()> {
        |_| ControlFlow::Continue(())
    }

    fn rosenbrock() -> Fn1<impl Fn(&[f64]) -> Option<Vec<f64>> + Sync> {
        Fn1(2, |x: &[f64]| {
            Some(vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]])
        })
    }

    /// Rosenbrock's function as least squares, r = (10 (x2 - x1^2), 1 - x1),
    /// from the classic start (-1.2, 1): the minimum (1, 1) with F = 0.
    /// It is a zero-residual problem, so Gauss–Newton converges
    /// quadratically at the end; the tolerance 1e-9 on x is what central
    /// differences (step 1e-6, error ~1e-12 in J) and F <= 1e-24 allow.
    #[test]
    fn rosenbrock_as_least_squares() {
        let s = LsqSettings {
            cost_tolerance: 1e-24,
            fd_step: 1e-6,
            ..LsqSettings::default()
        };
        let out = levenberg_marquardt(&rosenbrock(), &[-1.2, 1.0], &[1.0, 1.0], &s, &mut quiet())
            .unwrap();
        assert!(out.status.converged(), "{out:?}");
        assert!(
            (out.x[0] - 1.0).abs() < 1e-9 && (out.x[1] - 1.0).abs() < 1e-9,
            "{out:?}"
        );
        assert!(out.cost < 1e-18, "{out:?}");
        // The valley is curved: LM needs more than a couple of steps but
        // far fewer than Powell's hundreds of evaluations.
        assert!(out.iterations > 3 && out.iterations < 60, "{out:?}");
    }

    /// Scaling makes no difference to the path in scaled variables: the
    /// same Rosenbrock problem in units 1000x smaller (x' = 1e-3 x, so the
    /// residuals are r(x' / 1e-3)) with scale 1e-3 takes the same steps.
    #[test]
    fn scaling_is_invisible_in_scaled_variables() {
        let small = Fn1(2, |x: &[f64]| {
            let (a, b) = (x[0] * 1e3, x[1] * 1e3);
            Some(vec![10.0 * (b - a * a), 1.0 - a])
        });
        let s = LsqSettings {
            cost_tolerance: 1e-24,
            fd_step: 1e-6,
            ..LsqSettings::default()
        };
        let a = levenberg_marquardt(&rosenbrock(), &[-1.2, 1.0], &[1.0, 1.0], &s, &mut quiet())
            .unwrap();
        let b =
            levenberg_marquardt(&small, &[-1.2e-3, 1e-3], &[1e-3, 1e-3], &s, &mut quiet()).unwrap();
        assert_eq!(a.iterations, b.iterations);
        assert_eq!(a.status, b.status);
        // Same path up to the rounding of x * 1e-3 * 1e3 (a few ulps per step).
        assert!((a.x[0] - b.x[0] * 1e3).abs() < 1e-12, "{a:?} {b:?}");
    }

    /// r = A x - b with A 5x3 of full rank: with zero initial damping the
    /// first step is the Gauss–Newton step, which for a linear problem is
    /// the exact least-squares solution (forward differences are exact for
    /// a linear map up to round-off, step 1 keeps that at ~1e-15). The
    /// answer is checked against the normal equations A^T A x = A^T b solved
    /// by Cramer's rule (independent of the QR the solver uses), to 1e-10
    /// relative: cond(A^T A) here is ~1e2, so both are good to ~1e-13.
    #[test]
    fn linear_least_squares_in_one_step() {
        let a = [
            [1.0, 2.0, 0.5],
            [0.0, 1.0, -1.0],
            [3.0, -1.0, 2.0],
            [1.0, 1.0, 1.0],
            [-2.0, 0.5, 0.0],
        ];
        let b = [1.0, -2.0, 0.5, 3.0, 1.5];
        let p = Fn1(5, move |x: &[f64]| {
            Some(
                (0..5)
                    .map(|i| a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2] - b[i])
                    .collect(),
            )
        });
        let s = LsqSettings {
            differences: Differences::Forward,
            fd_step: 1.0,
            initial_damping: 0.0,
            ..LsqSettings::default()
        };
        let mut steps = Vec::new();
        let out = levenberg_marquardt(&p, &[0.0; 3], &[1.0; 3], &s, &mut |r: &LsqReport<'_>| {
            steps.push((r.iteration, r.accepted, r.x.to_vec()));
            ControlFlow::Continue(())
        })
        .unwrap();
        // Normal equations by Cramer's rule.
        let mut ata = [[0.0; 3]; 3];
        let mut atb = [0.0; 3];
        for i in 0..5 {
            for j in 0..3 {
                atb[j] += a[i][j] * b[i];
                for k in 0..3 {
                    ata[j][k] += a[i][j] * a[i][k];
                }
            }
        }
        let det3 = |m: &[[f64; 3]; 3]| {
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        };
        let d = det3(&ata);
        let exact: Vec<f64> = (0..3)
            .map(|c| {
                let mut m = ata;
                for r in 0..3 {
                    m[r][c] = atb[r];
                }
                det3(&m) / d
            })
            .collect();
        let (it, acc, x1) = &steps[0];
        assert_eq!((*it, *acc), (1, true));
        for (x, e) in x1.iter().zip(&exact) {
            assert!(
                (x - e).abs() <= 1e-10 * e.abs().max(1.0),
                "first step {x1:?} vs {exact:?}"
            );
        }
        assert!(out.status.converged(), "{out:?}");
        // Whatever follows the exact step is round-off (at most one more
        // step, moving x by ~1e-16).
        assert!(out.iterations <= 2, "{out:?}");
        for (x, x1) in out.x.iter().zip(x1) {
            assert!((x - x1).abs() <= 1e-12, "{out:?}");
        }
        // The residual of the solution is orthogonal to A's columns.
        for j in 0..3 {
            let g: f64 = a
                .iter()
                .zip(&out.residuals)
                .map(|(row, r)| row[j] * r)
                .sum();
            assert!(g.abs() < 1e-12, "A^T r = {g}");
        }
    }

    /// An exponential y = p0 exp(p1 t) through data made from it exactly
    /// (p = (2, -0.5)): a zero-residual problem; from (1, 0) LM finds the
    /// generating parameters to 1e-10 (quadratic convergence at the end;
    /// central differences with step 1e-6 give J to ~1e-11).
    #[test]
    fn zero_residual_exponential() {
        let t: Vec<f64> = (0..12).map(|i| i as f64 * 0.5).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-0.5 * t).exp()).collect();
        let p = Fn1(12, move |x: &[f64]| {
            Some(
                t.iter()
                    .zip(&y)
                    .map(|(t, y)| x[0] * (x[1] * t).exp() - y)
                    .collect(),
            )
        });
        let s = LsqSettings {
            cost_tolerance: 1e-26,
            fd_step: 1e-6,
            ..LsqSettings::default()
        };
        let out = levenberg_marquardt(&p, &[1.0, 0.0], &[1.0, 1.0], &s, &mut quiet()).unwrap();
        assert!(out.status.converged(), "{out:?}");
        assert!((out.x[0] - 2.0).abs() < 1e-10, "{out:?}");
        assert!((out.x[1] + 0.5).abs() < 1e-10, "{out:?}");
    }

    /// The same model through perturbed data: a non-zero-residual problem.
    /// Its minimum is found independently: for fixed p1 the best p0 is
    /// linear, p0(p1) = sum(y e) / sum(e e) with e = exp(p1 t), and p1 is
    /// the root of the remaining stationarity condition
    /// sum((p0 e - y) t e) = 0, found by bisection to 1e-15. LM (central
    /// differences, step 1e-5 in scaled variables) agrees to 1e-8: its
    /// fixed point has J_fd^T r = 0, and the O(h^2) = 1e-10 Jacobian error
    /// times |r| ~ 0.1 moves it by well under that.
    #[test]
    fn non_zero_residual_exponential_matches_the_stationary_point() {
        let t: Vec<f64> = (0..15).map(|i| i as f64 * 0.4).collect();
        let y: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| 2.0 * (-0.5 * t).exp() + 0.05 * ((i * 7 % 5) as f64 - 2.0))
            .collect();
        let (tt, yy) = (t.clone(), y.clone());
        let p = Fn1(15, move |x: &[f64]| {
            Some(
                tt.iter()
                    .zip(&yy)
                    .map(|(t, y)| x[0] * (x[1] * t).exp() - y)
                    .collect(),
            )
        });
        let s = LsqSettings {
            fd_step: 1e-5,
            ftol: 1e-15,
            xtol: 1e-12,
            ..LsqSettings::default()
        };
        let out = levenberg_marquardt(&p, &[1.0, 0.0], &[1.0, 1.0], &s, &mut quiet()).unwrap();
        assert!(out.status.converged(), "{out:?}");
        let p0_of = |p1: f64| {
            let (mut num, mut den) = (0.0, 0.0);
            for (t, y) in t.iter().zip(&y) {
                let e = (p1 * t).exp();
                num += y * e;
                den += e * e;
            }
            num / den
        };
        let stationarity = |p1: f64| {
            let p0 = p0_of(p1);
            t.iter()
                .zip(&y)
                .map(|(t, y)| {
                    let e = (p1 * t).exp();
                    (p0 * e - y) * t * e
                })
                .sum::<f64>()
        };
        let (mut lo, mut hi) = (-2.0, -0.1);
        assert!(stationarity(lo) * stationarity(hi) < 0.0);
        while hi - lo > 1e-15 {
            let mid = 0.5 * (lo + hi);
            if stationarity(lo) * stationarity(mid) <= 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let p1 = 0.5 * (lo + hi);
        let p0 = p0_of(p1);
        assert!(out.cost > 1e-3, "the residual is not zero: {}", out.cost);
        assert!((out.x[1] - p1).abs() < 1e-8, "{:?} vs p1 {p1}", out.x);
        assert!((out.x[0] - p0).abs() < 1e-8, "{:?} vs p0 {p0}", out.x);
    }

    /// Blocks on several threads give bit-for-bit the result of one thread:
    /// the 15 residuals of the exponential split into 5 blocks of 3.
    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        struct Blocks;
        impl LeastSquaresProblem for Blocks {
            fn blocks(&self) -> usize {
                5
            }
            fn residual_count(&self, _block: usize) -> usize {
                3
            }
            fn block_residuals(&self, block: usize, x: &[f64], out: &mut [f64]) -> bool {
                for (k, o) in out.iter_mut().enumerate() {
                    let i = block * 3 + k;
                    let t = i as f64 * 0.4;
                    let y = 2.0 * (-0.5 * t).exp() + 0.05 * ((i * 7 % 5) as f64 - 2.0);
                    *o = x[0] * (x[1] * t).exp() - y;
                }
                true
            }
        }
        let run = |threads| {
            let s = LsqSettings {
                threads,
                ..LsqSettings::default()
            };
            levenberg_marquardt(&Blocks, &[1.0, 0.0], &[1.0, 1.0], &s, &mut quiet()).unwrap()
        };
        let one = run(1);
        assert!(one.status.converged());
        for threads in [2, 3, 8] {
            assert_eq!(run(threads), one, "{threads} threads");
        }
        // 5 blocks per point, every point evaluated whole.
        assert_eq!(one.block_evaluations, 5 * one.evaluations);
    }

    /// A start without a value ends at once; a trial without a value is a
    /// rejected step (the damping grows and a shorter step is tried).
    #[test]
    fn points_without_a_value() {
        let p = Fn1(2, |x: &[f64]| {
            (x[0] < 5.0).then(|| vec![x[0] - 10.0, 0.1 * x[1]])
        });
        let out = levenberg_marquardt(
            &p,
            &[6.0, 0.0],
            &[1.0, 1.0],
            &LsqSettings::default(),
            &mut quiet(),
        )
        .unwrap();
        assert_eq!(out.status, LsqStatus::InfeasibleStart);
        assert_eq!(out.evaluations, 1);
        // From 0 the Gauss-Newton step goes to 10, where there is no value;
        // the solver backs off and ends near the edge of the region at 5.
        let out = levenberg_marquardt(
            &p,
            &[0.0, 1.0],
            &[1.0, 1.0],
            &LsqSettings {
                max_iterations: 200,
                ..LsqSettings::default()
            },
            &mut quiet(),
        )
        .unwrap();
        assert!(out.x[0] > 4.9 && out.x[0] < 5.0, "{out:?}");
        assert!(out.accepted_steps < out.iterations, "{out:?}");
    }

    /// The observer sees every iteration and can stop the solve.
    #[test]
    fn the_observer_cancels() {
        let mut seen = 0;
        let out = levenberg_marquardt(
            &rosenbrock(),
            &[-1.2, 1.0],
            &[1.0, 1.0],
            &LsqSettings::default(),
            &mut |r: &LsqReport<'_>| {
                seen += 1;
                assert_eq!(r.iteration, seen);
                if seen == 2 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            },
        )
        .unwrap();
        assert_eq!(out.status, LsqStatus::Cancelled);
        assert_eq!(out.iterations, 2);
    }

    /// Bad input is refused, naming the field.
    #[test]
    fn invalid_input() {
        let s = LsqSettings::default();
        let e = |x0: &[f64], sc: &[f64], s: &LsqSettings| {
            levenberg_marquardt(&rosenbrock(), x0, sc, s, &mut quiet())
                .unwrap_err()
                .to_string()
        };
        assert!(e(&[], &[], &s).contains("x0"));
        assert!(e(&[1.0, f64::NAN], &[1.0, 1.0], &s).contains("x0[1]"));
        assert!(e(&[1.0, 1.0], &[1.0], &s).contains("scale"));
        assert!(e(&[1.0, 1.0], &[1.0, 0.0], &s).contains("scale[1]"));
        let bad = LsqSettings { fd_step: 0.0, ..s };
        assert!(e(&[1.0, 1.0], &[1.0, 1.0], &bad).contains("fd_step"));
        let bad = LsqSettings { threads: 0, ..s };
        assert!(e(&[1.0, 1.0], &[1.0, 1.0], &bad).contains("threads"));
    }
}
