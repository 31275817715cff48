//! Generic derivative-free minimisation: Powell's conjugate-direction method
//! with a bracketing step (`mnbrak`) and Brent's parabolic/golden line search,
//! in the form given by Numerical Recipes (spec section 6). This module knows
//! nothing about rockets: the problem is a [`CostFunction`] over `&[f64]`, the
//! solver is [`powell`], and progress and cancellation go through an
//! [`Observer`].
//!
//! The iteration and evaluation counts are part of the contract (another,
//! independent implementation must agree exactly), so the algorithm follows
//! the published description step by step: every call of the cost counts as
//! one evaluation, nothing is cached, and the re-evaluations at the start of
//! the bracketing and of Brent's search are deliberate.
//!
//! Two guards make the method total on hostile input, without changing its
//! behaviour for finite costs:
//! - a non-finite cost value (NaN or ±∞) is replaced by [`INFEASIBLE`], so
//!   comparisons stay ordered and differences stay finite;
//! - the bracketing never evaluates or returns a non-finite abscissa: a
//!   non-finite parabolic step falls back to the golden step (which is what
//!   IEEE comparisons on a NaN step do anyway), and if even the golden step
//!   overflows, bracketing stops with the triple it has, which Brent then
//!   searches as it is.

use std::ops::ControlFlow;

/// The "infeasible" wall value: a cost at or above this marks a point where
/// no result exists (spec section 6: out of bounds or a failed run scores
/// `1e30`). A start point scoring this ends [`powell`] with
/// [`PowellStatus::NoFeasibleStart`].
pub const INFEASIBLE: f64 = 1e30;

/// Relative tolerance of every line minimisation inside [`powell`]
/// (the `TOL` of `linmin`, spec section 6).
pub const LINE_TOLERANCE: f64 = 2e-4;

/// Ratio by which successive bracketing intervals are magnified (`GOLD`).
pub const BRACKET_GOLD: f64 = 1.618034;

/// Largest magnification allowed for a parabolic bracketing step
/// (`GLIMIT`).
pub const BRACKET_GROWTH_LIMIT: f64 = 100.0;

/// Guard against division by zero in the parabolic bracketing step (`TINY`).
pub const BRACKET_TINY: f64 = 1e-20;

/// Most iterations Brent's search may take before giving up (`ITMAX`).
pub const BRENT_MAX_ITERATIONS: u32 = 100;

/// Golden-section fraction used by Brent's search (`CGOLD`, (3 - √5) / 2).
pub const BRENT_CGOLD: f64 = 0.3819660;

/// Absolute tolerance floor of Brent's search, for a minimum at zero
/// (`ZEPS`).
pub const BRENT_ZEPS: f64 = 1e-10;

/// Absolute term of Powell's relative convergence test, for a cost of
/// exactly zero (`TINY` in `powell`).
pub const POWELL_TINY: f64 = 1e-25;

/// A scalar cost over an N-dimensional parameter vector.
///
/// Implemented for every `FnMut(&[f64]) -> f64` closure. The cost may
/// return [`INFEASIBLE`] (or more) where no value exists; a non-finite
/// return is treated as [`INFEASIBLE`].
pub trait CostFunction {
    /// The cost at `x`. Each call counts as one evaluation.
    fn cost(&mut self, x: &[f64]) -> f64;
}

impl<F> CostFunction for F
where
    F: FnMut(&[f64]) -> f64,
{
    fn cost(&mut self, x: &[f64]) -> f64 {
        self(x)
    }
}

/// Progress of one Powell iteration, handed to an [`Observer`] after the
/// sweep of line minimisations and before the convergence test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationReport<'a> {
    /// The iteration just swept, counted from 1.
    pub iteration: u32,
    /// The current point (the end of the sweep).
    pub x: &'a [f64],
    /// The cost at `x`.
    pub cost: f64,
    /// Cost evaluations so far, all included.
    pub evaluations: u64,
}

/// Receives progress once per Powell iteration and may cancel the run.
///
/// Implemented for every `FnMut(&IterationReport) -> ControlFlow<()>`
/// closure.
pub trait Observer {
    /// Called once per iteration; return [`ControlFlow::Break`] to stop the
    /// run with [`PowellStatus::Cancelled`].
    fn on_iteration(&mut self, report: &IterationReport<'_>) -> ControlFlow<()>;
}

impl<F> Observer for F
where
    F: FnMut(&IterationReport<'_>) -> ControlFlow<()>,
{
    fn on_iteration(&mut self, report: &IterationReport<'_>) -> ControlFlow<()> {
        self(report)
    }
}

/// An observer that watches nothing and never cancels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoopObserver;

impl Observer for NoopObserver {
    fn on_iteration(&mut self, _report: &IterationReport<'_>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Stopping rules of [`powell`] (spec section 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowellSettings {
    /// Relative tolerance on the decrease of the cost over one iteration:
    /// converged when `2 (f_start - f_end) <= ftol (|f_start| + |f_end|) +
    /// 1e-25`. Finite and `>= 0`.
    pub ftol: f64,
    /// Absolute floor: converged when the cost at the end of an iteration is
    /// `<=` this. Finite.
    pub cost_tolerance: f64,
    /// Iterations allowed before stopping with
    /// [`PowellStatus::MaxIterations`]. At least 1.
    pub max_iterations: u32,
}

impl Default for PowellSettings {
    /// `ftol` 1e-10, `cost_tolerance` 1e-14, `max_iterations` 200 (spec
    /// section 6).
    fn default() -> Self {
        Self {
            ftol: 1e-10,
            cost_tolerance: 1e-14,
            max_iterations: 200,
        }
    }
}

/// How a [`powell`] run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PowellStatus {
    /// The relative decrease test or the absolute cost floor was met.
    Converged,
    /// `max_iterations` iterations ran without meeting the tests.
    MaxIterations,
    /// A line search exceeded [`BRENT_MAX_ITERATIONS`]; the outcome holds
    /// the best point that search saw.
    BrentMaxIterations,
    /// The start point scored [`INFEASIBLE`]; nothing else was evaluated.
    NoFeasibleStart,
    /// The observer asked to stop.
    Cancelled,
}

/// Result of a [`powell`] run, whatever its status.
#[derive(Debug, Clone, PartialEq)]
pub struct PowellOutcome {
    /// Final point.
    pub x: Vec<f64>,
    /// Cost at `x` (as last evaluated).
    pub cost: f64,
    /// Iterations started, the one that met a stopping rule included
    /// (0 for [`PowellStatus::NoFeasibleStart`]).
    pub iterations: u32,
    /// Every call of the cost, the initial one included.
    pub evaluations: u64,
    /// Why the run ended.
    pub status: PowellStatus,
}

/// A bracketing triple from [`bracket_minimum`]: `b` lies between `a` and
/// `c`, and normally `fb <= fa` and `fb <= fc`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bracket {
    /// One end of the bracket.
    pub a: f64,
    /// The interior point.
    pub b: f64,
    /// The other end of the bracket.
    pub c: f64,
    /// Function value at `a`.
    pub fa: f64,
    /// Function value at `b`.
    pub fb: f64,
    /// Function value at `c`.
    pub fc: f64,
    /// Function evaluations made.
    pub evaluations: u64,
}

/// Result of [`brent_minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineMinimum {
    /// Abscissa of the minimum (the best point seen if not converged).
    pub x: f64,
    /// Function value at `x`.
    pub fx: f64,
    /// Function evaluations made, the initial one at the interior point
    /// included.
    pub evaluations: u64,
    /// `false` when [`BRENT_MAX_ITERATIONS`] ran out before the tolerance
    /// was met.
    pub converged: bool,
}

/// Invalid input to the minimisers; each variant names the field and the
/// rule it broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimError {
    /// `x0` has no components.
    #[error("x0: must have at least one component")]
    EmptyStart,
    /// A component of `x0` is NaN or infinite.
    #[error("x0[{index}]: must be finite, got {value}")]
    NonFiniteStart {
        /// Index of the offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `initial_step` and `x0` differ in length.
    #[error("initial_step: length must equal x0's length {expected}, got {got}")]
    StepLengthMismatch {
        /// Length of `x0`.
        expected: usize,
        /// Length of `initial_step`.
        got: usize,
    },
    /// A component of `initial_step` is zero, NaN or infinite.
    #[error("initial_step[{index}]: must be finite and non-zero, got {value}")]
    BadStep {
        /// Index of the offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `settings.ftol` is negative, NaN or infinite.
    #[error("settings.ftol: must be finite and >= 0, got {value}")]
    BadFtol {
        /// The rejected value.
        value: f64,
    },
    /// `settings.cost_tolerance` is NaN or infinite.
    #[error("settings.cost_tolerance: must be finite, got {value}")]
    BadCostTolerance {
        /// The rejected value.
        value: f64,
    },
    /// `settings.max_iterations` is zero.
    #[error("settings.max_iterations: must be >= 1, got 0")]
    ZeroMaxIterations,
    /// A 1-D abscissa is NaN or infinite.
    #[error("{name}: must be finite, got {value}")]
    NonFiniteAbscissa {
        /// Name of the argument.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The two starting abscissae of [`bracket_minimum`] coincide, or are
    /// so far apart that the first golden step overflows.
    #[error("b - a: must be non-zero and the golden step from it finite, got {value}")]
    BadInitialInterval {
        /// `b - a`.
        value: f64,
    },
    /// The interior point of [`brent_minimize`] is not between the ends.
    #[error("bx: must lie between ax ({ax}) and cx ({cx}), got {bx}")]
    NotBracketed {
        /// One end.
        ax: f64,
        /// The interior point.
        bx: f64,
        /// The other end.
        cx: f64,
    },
    /// The tolerance of [`brent_minimize`] is negative, NaN or infinite.
    #[error("tol: must be finite and >= 0, got {value}")]
    BadLineTolerance {
        /// The rejected value.
        value: f64,
    },
}

/// A finite cost as is; anything non-finite becomes [`INFEASIBLE`] so the
/// bracketing and Brent arithmetic never sees NaN or ∞.
fn sanitize(value: f64) -> f64 {
    if value.is_finite() {
        value
    } else {
        INFEASIBLE
    }
}

/// `|a|` with the sign of `b`, where `b >= 0` (including `-0.0`) counts as
/// positive — the Fortran/NR `SIGN`.
fn sign(a: f64, b: f64) -> f64 {
    if b >= 0.0 {
        a.abs()
    } else {
        -a.abs()
    }
}

/// The cost wrapped with an evaluation counter and [`sanitize`].
struct Counted<'c, C: ?Sized> {
    cost: &'c mut C,
    evaluations: u64,
}

impl<C: CostFunction + ?Sized> Counted<'_, C> {
    fn eval(&mut self, x: &[f64]) -> f64 {
        self.evaluations += 1;
        sanitize(self.cost.cost(x))
    }
}

/// A bracket without the count (the caller counts).
#[derive(Debug, Clone, Copy)]
struct Triple {
    a: f64,
    b: f64,
    c: f64,
    fa: f64,
    fb: f64,
    fc: f64,
}

/// The golden step beyond `c`, away from `b`.
fn golden_step(b: f64, c: f64) -> f64 {
    c + BRACKET_GOLD * (c - b)
}

/// `mnbrak`: from `ax`, `bx`, search downhill for a triple with the middle
/// value lowest. `g` must already be sanitised (finite values).
fn mnbrak<G: FnMut(f64) -> f64>(g: &mut G, ax: f64, bx: f64) -> Triple {
    let (mut ax, mut bx) = (ax, bx);
    let mut fa = g(ax);
    let mut fb = g(bx);
    if fb > fa {
        std::mem::swap(&mut ax, &mut bx);
        std::mem::swap(&mut fa, &mut fb);
    }
    let mut cx = golden_step(ax, bx);
    if !cx.is_finite() {
        // Only reachable with an overflowing first interval; the public
        // entry point rejects that, linmin starts from (0, 1).
        return Triple {
            a: ax,
            b: bx,
            c: bx,
            fa,
            fb,
            fc: fb,
        };
    }
    let mut fc = g(cx);
    while fb > fc {
        let r = (bx - ax) * (fb - fc);
        let q = (bx - cx) * (fb - fa);
        let u_par = bx
            - ((bx - cx) * q - (bx - ax) * r)
                / (2.0 * sign(f64::max((q - r).abs(), BRACKET_TINY), q - r));
        let ulim = bx + BRACKET_GROWTH_LIMIT * (cx - bx);
        // When the golden step itself overflows there is nowhere finite left
        // to look: stop with what we have.
        let mut stop = false;
        let (u, fu);
        if !u_par.is_finite() || !ulim.is_finite() {
            // A NaN step fails every comparison below, so it would land in
            // the golden branch anyway; make that explicit.
            let ug = golden_step(bx, cx);
            if !ug.is_finite() {
                break;
            }
            u = ug;
            fu = g(u);
        } else if (bx - u_par) * (u_par - cx) > 0.0 {
            // Parabolic step between b and c.
            let fpar = g(u_par);
            if fpar < fc {
                return Triple {
                    a: bx,
                    b: u_par,
                    c: cx,
                    fa: fb,
                    fb: fpar,
                    fc,
                };
            } else if fpar > fb {
                return Triple {
                    a: ax,
                    b: bx,
                    c: u_par,
                    fa,
                    fb,
                    fc: fpar,
                };
            }
            let ug = golden_step(bx, cx);
            if !ug.is_finite() {
                break;
            }
            u = ug;
            fu = g(u);
        } else if (cx - u_par) * (u_par - ulim) > 0.0 {
            // Parabolic step between c and its allowed limit.
            let fpar = g(u_par);
            if fpar < fc {
                let ug = golden_step(cx, u_par);
                if ug.is_finite() {
                    bx = cx;
                    cx = u_par;
                    fb = fc;
                    fc = fpar;
                    u = ug;
                    fu = g(u);
                } else {
                    u = u_par;
                    fu = fpar;
                    stop = true;
                }
            } else {
                u = u_par;
                fu = fpar;
            }
        } else if (u_par - ulim) * (ulim - cx) >= 0.0 {
            // Parabolic step beyond the limit: clamp to it.
            u = ulim;
            fu = g(u);
        } else {
            let ug = golden_step(bx, cx);
            if !ug.is_finite() {
                break;
            }
            u = ug;
            fu = g(u);
        }
        ax = bx;
        bx = cx;
        cx = u;
        fa = fb;
        fb = fc;
        fc = fu;
        if stop {
            break;
        }
    }
    Triple {
        a: ax,
        b: bx,
        c: cx,
        fa,
        fb,
        fc,
    }
}

/// Outcome of the internal Brent search.
#[derive(Debug, Clone, Copy)]
struct BrentResult {
    x: f64,
    fx: f64,
    converged: bool,
}

/// `brent`: minimise `g` inside the bracket `(ax, bx, cx)` to fractional
/// precision `tol`. `g` must already be sanitised.
fn brent<G: FnMut(f64) -> f64>(g: &mut G, ax: f64, bx: f64, cx: f64, tol: f64) -> BrentResult {
    let mut a = ax.min(cx);
    let mut b = ax.max(cx);
    let mut x = bx;
    let mut w = bx;
    let mut v = bx;
    let mut fx = g(x);
    let mut fw = fx;
    let mut fv = fx;
    // e: the step before last; d: the last step.
    let mut e: f64 = 0.0;
    let mut d: f64 = 0.0;
    for _ in 0..BRENT_MAX_ITERATIONS {
        let xm = 0.5 * (a + b);
        let tol1 = tol * x.abs() + BRENT_ZEPS;
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            return BrentResult {
                x,
                fx,
                converged: true,
            };
        }
        if e.abs() > tol1 {
            // Trial parabola through x, w, v.
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = e;
            e = d;
            if p.abs() >= (0.5 * q * etemp).abs() || p <= q * (a - x) || p >= q * (b - x) {
                e = if x >= xm { a - x } else { b - x };
                d = BRENT_CGOLD * e;
            } else {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = sign(tol1, xm - x);
                }
            }
        } else {
            e = if x >= xm { a - x } else { b - x };
            d = BRENT_CGOLD * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else {
            x + sign(tol1, d)
        };
        let fu = g(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            v = w;
            w = x;
            x = u;
            fv = fw;
            fw = fx;
            fx = fu;
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            // Exact equality on purpose: these ask whether two of the
            // remembered abscissae are the same stored point (set by
            // assignment), not whether two values are close.
            #[allow(clippy::float_cmp)]
            let (w_is_x, v_is_x, v_is_w) = (w == x, v == x, v == w);
            if fu <= fw || w_is_x {
                v = w;
                w = u;
                fv = fw;
                fw = fu;
            } else if fu <= fv || v_is_x || v_is_w {
                v = u;
                fv = fu;
            }
        }
    }
    BrentResult {
        x,
        fx,
        converged: false,
    }
}

/// `linmin`: minimise the cost from `p` along `xi` (bracketing from steps 0
/// and 1, then Brent to relative precision `tol`), then move `p` to the
/// minimum, scale `xi` to the displacement actually taken and set `fret`.
/// Returns `false` when Brent ran out of iterations (the best point seen is
/// applied all the same).
fn linmin<C: CostFunction + ?Sized>(
    cost: &mut Counted<'_, C>,
    p: &mut [f64],
    xi: &mut [f64],
    fret: &mut f64,
    scratch: &mut [f64],
    tol: f64,
) -> bool {
    let result = {
        let (p_ro, xi_ro) = (&*p, &*xi);
        let mut g = |s: f64| {
            for ((t, &pj), &dj) in scratch.iter_mut().zip(p_ro).zip(xi_ro) {
                *t = pj + s * dj;
            }
            cost.eval(scratch)
        };
        let br = mnbrak(&mut g, 0.0, 1.0);
        brent(&mut g, br.a, br.b, br.c, tol)
    };
    for (pj, dj) in p.iter_mut().zip(xi.iter_mut()) {
        *dj *= result.x;
        *pj += *dj;
    }
    *fret = result.fx;
    result.converged
}

fn validate(x0: &[f64], initial_step: &[f64], settings: &PowellSettings) -> Result<(), OptimError> {
    if x0.is_empty() {
        return Err(OptimError::EmptyStart);
    }
    if let Some((index, &value)) = x0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(OptimError::NonFiniteStart { index, value });
    }
    if initial_step.len() != x0.len() {
        return Err(OptimError::StepLengthMismatch {
            expected: x0.len(),
            got: initial_step.len(),
        });
    }
    if let Some((index, &value)) = initial_step
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v == 0.0)
    {
        return Err(OptimError::BadStep { index, value });
    }
    if !(settings.ftol.is_finite() && settings.ftol >= 0.0) {
        return Err(OptimError::BadFtol {
            value: settings.ftol,
        });
    }
    if !settings.cost_tolerance.is_finite() {
        return Err(OptimError::BadCostTolerance {
            value: settings.cost_tolerance,
        });
    }
    if settings.max_iterations == 0 {
        return Err(OptimError::ZeroMaxIterations);
    }
    Ok(())
}

/// Minimise `cost` from `x0` by Powell's conjugate-direction method
/// (spec section 6; Numerical Recipes' `powell` / `linmin` / `mnbrak` /
/// `brent`).
///
/// The initial directions are the columns of `diag(initial_step)`. Each
/// iteration line-minimises along a copy of every direction in turn,
/// reports to `observer`, then tests convergence: `2 (f_start - f_end) <=
/// ftol (|f_start| + |f_end|) + 1e-25`, or `f_end <= cost_tolerance`. If
/// not converged, the extrapolated point `2 p - p_start` is evaluated and,
/// when Powell's test allows, the direction of largest decrease is dropped
/// (the last direction takes its place) and the line-minimised average
/// direction becomes the last one.
///
/// Returns `Err` only for invalid input (empty or non-finite `x0`, an
/// `initial_step` of the wrong length or with a zero or non-finite entry,
/// or bad `settings`); every run, whatever its [`PowellStatus`], is an
/// `Ok` outcome.
pub fn powell<C: CostFunction + ?Sized, O: Observer + ?Sized>(
    cost: &mut C,
    x0: &[f64],
    initial_step: &[f64],
    settings: &PowellSettings,
    observer: &mut O,
) -> Result<PowellOutcome, OptimError> {
    run_powell(cost, x0, initial_step, settings, observer, LINE_TOLERANCE)
}

/// [`powell`] with the line tolerance as a parameter, so tests can force
/// Brent to run out of iterations; production always uses
/// [`LINE_TOLERANCE`].
fn run_powell<C: CostFunction + ?Sized, O: Observer + ?Sized>(
    cost: &mut C,
    x0: &[f64],
    initial_step: &[f64],
    settings: &PowellSettings,
    observer: &mut O,
    line_tolerance: f64,
) -> Result<PowellOutcome, OptimError> {
    validate(x0, initial_step, settings)?;
    let n = x0.len();
    let mut cost = Counted {
        cost,
        evaluations: 0,
    };
    let mut directions: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut column = vec![0.0; n];
            column[i] = initial_step[i];
            column
        })
        .collect();
    let mut p = x0.to_vec();
    let mut scratch = vec![0.0; n];
    let mut fret = cost.eval(&p);
    let outcome = |p: Vec<f64>, fret: f64, iterations: u32, evaluations: u64, status| {
        Ok(PowellOutcome {
            x: p,
            cost: fret,
            iterations,
            evaluations,
            status,
        })
    };
    if fret >= INFEASIBLE {
        return outcome(p, fret, 0, cost.evaluations, PowellStatus::NoFeasibleStart);
    }
    let mut pt = p.clone();
    let mut ptt = vec![0.0; n];
    let mut xit = vec![0.0; n];
    let mut iter: u32 = 0;
    loop {
        iter += 1;
        let fp = fret;
        let mut ibig = 0;
        let mut del = 0.0;
        for (i, direction) in directions.iter().enumerate() {
            xit.copy_from_slice(direction);
            let fptt = fret;
            if !linmin(
                &mut cost,
                &mut p,
                &mut xit,
                &mut fret,
                &mut scratch,
                line_tolerance,
            ) {
                return outcome(
                    p,
                    fret,
                    iter,
                    cost.evaluations,
                    PowellStatus::BrentMaxIterations,
                );
            }
            if fptt - fret > del {
                del = fptt - fret;
                ibig = i;
            }
        }
        let report = IterationReport {
            iteration: iter,
            x: &p,
            cost: fret,
            evaluations: cost.evaluations,
        };
        if observer.on_iteration(&report).is_break() {
            return outcome(p, fret, iter, cost.evaluations, PowellStatus::Cancelled);
        }
        if 2.0 * (fp - fret) <= settings.ftol * (fp.abs() + fret.abs()) + POWELL_TINY
            || fret <= settings.cost_tolerance
        {
            return outcome(p, fret, iter, cost.evaluations, PowellStatus::Converged);
        }
        if iter == settings.max_iterations {
            return outcome(p, fret, iter, cost.evaluations, PowellStatus::MaxIterations);
        }
        for j in 0..n {
            ptt[j] = 2.0 * p[j] - pt[j];
            xit[j] = p[j] - pt[j];
            pt[j] = p[j];
        }
        let fptt = cost.eval(&ptt);
        if fptt < fp {
            let a = fp - fret - del;
            let b = fp - fptt;
            let t = 2.0 * (fp - 2.0 * fret + fptt) * (a * a) - del * (b * b);
            if t < 0.0 {
                if !linmin(
                    &mut cost,
                    &mut p,
                    &mut xit,
                    &mut fret,
                    &mut scratch,
                    line_tolerance,
                ) {
                    return outcome(
                        p,
                        fret,
                        iter,
                        cost.evaluations,
                        PowellStatus::BrentMaxIterations,
                    );
                }
                directions.swap(ibig, n - 1);
                directions[n - 1].copy_from_slice(&xit);
            }
        }
    }
}

/// Bracket a minimum of the 1-D function `f` starting from the abscissae
/// `a` and `b` (Numerical Recipes' `mnbrak`, constants [`BRACKET_GOLD`],
/// [`BRACKET_GROWTH_LIMIT`], [`BRACKET_TINY`]).
///
/// Both starting points are evaluated. Non-finite values of `f` count as
/// [`INFEASIBLE`]. Should the search run off to where the golden step
/// overflows (a function decreasing without bound), it stops with the
/// last triple, which then does not satisfy `fb <= fc`.
pub fn bracket_minimum<F: FnMut(f64) -> f64>(
    mut f: F,
    a: f64,
    b: f64,
) -> Result<Bracket, OptimError> {
    if !a.is_finite() {
        return Err(OptimError::NonFiniteAbscissa {
            name: "a",
            value: a,
        });
    }
    if !b.is_finite() {
        return Err(OptimError::NonFiniteAbscissa {
            name: "b",
            value: b,
        });
    }
    let width = b - a;
    if width == 0.0 || !(BRACKET_GOLD * width).is_finite() || !golden_step(a, b).is_finite() {
        return Err(OptimError::BadInitialInterval { value: width });
    }
    let mut evaluations = 0;
    let mut g = |s: f64| {
        evaluations += 1;
        sanitize(f(s))
    };
    let t = mnbrak(&mut g, a, b);
    Ok(Bracket {
        a: t.a,
        b: t.b,
        c: t.c,
        fa: t.fa,
        fb: t.fb,
        fc: t.fc,
        evaluations,
    })
}

/// Minimise the 1-D function `f` inside the bracket `(ax, bx, cx)` to
/// fractional precision `tol` by Brent's method (Numerical Recipes'
/// `brent`, constants [`BRENT_MAX_ITERATIONS`], [`BRENT_CGOLD`],
/// [`BRENT_ZEPS`]): the result is within about `2 tol |x| + 2e-10` of the
/// minimum.
///
/// `bx` must lie between `ax` and `cx` (either order); `f(bx)` is
/// evaluated first. Non-finite values of `f` count as [`INFEASIBLE`].
pub fn brent_minimize<F: FnMut(f64) -> f64>(
    mut f: F,
    ax: f64,
    bx: f64,
    cx: f64,
    tol: f64,
) -> Result<LineMinimum, OptimError> {
    for (name, value) in [("ax", ax), ("bx", bx), ("cx", cx)] {
        if !value.is_finite() {
            return Err(OptimError::NonFiniteAbscissa { name, value });
        }
    }
    if !(ax.min(cx) <= bx && bx <= ax.max(cx)) {
        return Err(OptimError::NotBracketed { ax, bx, cx });
    }
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(OptimError::BadLineTolerance { value: tol });
    }
    let mut evaluations = 0;
    let mut g = |s: f64| {
        evaluations += 1;
        sanitize(f(s))
    };
    let r = brent(&mut g, ax, bx, cx, tol);
    Ok(LineMinimum {
        x: r.x,
        fx: r.fx,
        evaluations,
        converged: r.converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use rstest::rstest;
    use std::cell::Cell;
    use std::f64::consts::PI;

    // ---- shared test problems -------------------------------------------

    fn rosenbrock(x: &[f64]) -> f64 {
        100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2)
    }

    const BOWL_MIN: [f64; 2] = [1.0, -2.0];
    const BOWL_FLOOR: f64 = 3.0;

    /// `(x - x*)^T H (x - x*) + 3` with `H = R diag(1, 10) R^T`, `R` a
    /// 30 degree rotation: a bowl whose axes are not the coordinate axes, so
    /// the coordinate directions are not conjugate and Powell has to build
    /// conjugate ones.
    fn rotated_bowl(x: &[f64]) -> f64 {
        let theta = 30f64.to_radians();
        let (c, s) = (theta.cos(), theta.sin());
        let (l1, l2) = (1.0, 10.0);
        let h = [
            [c * c * l1 + s * s * l2, c * s * (l1 - l2)],
            [c * s * (l1 - l2), s * s * l1 + c * c * l2],
        ];
        let d = [x[0] - BOWL_MIN[0], x[1] - BOWL_MIN[1]];
        d[0] * (h[0][0] * d[0] + h[0][1] * d[1])
            + d[1] * (h[1][0] * d[0] + h[1][1] * d[1])
            + BOWL_FLOOR
    }

    /// A bowl centred at (3, -1), walled off outside the box [-2, 2]^2, so
    /// its feasible minimum (2, -1) sits on the wall. A point on the bound is
    /// inside, as in the design problem (spec section 6).
    fn boxed_bowl(x: &[f64]) -> f64 {
        if x.iter().all(|v| v.abs() <= 2.0) {
            (x[0] - 3.0).powi(2) + (x[1] + 1.0).powi(2)
        } else {
            INFEASIBLE
        }
    }

    fn run(f: fn(&[f64]) -> f64, x0: &[f64], step: &[f64], s: &PowellSettings) -> PowellOutcome {
        let mut f = f;
        powell(&mut f, x0, step, s, &mut NoopObserver).expect("valid settings")
    }

    fn settings(ftol: f64) -> PowellSettings {
        PowellSettings {
            ftol,
            ..PowellSettings::default()
        }
    }

    // ---- brent alone ------------------------------------------------------

    #[rstest]
    #[case::shifted_parabola(|x: f64| (x - 2.0).powi(2) + 1.0, (0.0, 1.0, 5.0), 2.0, 1.0)]
    #[case::cosine(|x: f64| x.cos(), (2.0, 3.0, 4.0), PI, -1.0)]
    #[case::exp_minus_linear(|x: f64| x.exp() - 2.0 * x, (0.0, 1.0, 2.0), 2f64.ln(), 2.0 - 2.0 * 2f64.ln())]
    #[case::reversed_bracket(|x: f64| (x + 1.5).powi(4), (0.0, -1.0, -4.0), -1.5, 0.0)]
    fn brent_finds_known_minimum(
        #[case] f: fn(f64) -> f64,
        #[case] bracket: (f64, f64, f64),
        #[case] x_star: f64,
        #[case] f_star: f64,
        #[values(LINE_TOLERANCE, 1e-8)] tol: f64,
    ) {
        let calls = Cell::new(0_u64);
        let r = brent_minimize(
            |x| {
                calls.set(calls.get() + 1);
                f(x)
            },
            bracket.0,
            bracket.1,
            bracket.2,
            tol,
        )
        .unwrap();
        assert!(r.converged);
        assert_eq!(r.evaluations, calls.get());
        // Brent stops once the bracket [a, b] around x, which still holds
        // the minimum, is within tol2 = 2 (tol |x| + ZEPS) of x on both
        // sides; that is the guaranteed bound on |x - x*|.
        let bound = 2.0 * (tol * r.x.abs() + BRENT_ZEPS);
        assert_abs_diff_eq!(r.x, x_star, epsilon = bound);
        assert_abs_diff_eq!(r.fx, f(r.x), epsilon = 0.0);
        // fx can only be at or above the true minimum value.
        assert!(r.fx >= f_star - 1e-15, "fx {} below f* {}", r.fx, f_star);
    }

    #[test]
    fn brent_reports_running_out_of_iterations_at_best_point() {
        // With tol = 0 the stopping width is 4 ZEPS = 4e-10, below the
        // spacing of doubles near 1e7 (1.9e-9): the bracket can never get
        // that narrow, so ITMAX runs out. The best point seen is returned.
        let centre = 1e7;
        let f = |x: f64| (x - centre - 0.3).powi(2);
        let r = brent_minimize(f, centre - 1.0, centre, centre + 1.0, 0.0).unwrap();
        assert!(!r.converged);
        assert_eq!(r.evaluations, 1 + u64::from(BRENT_MAX_ITERATIONS));
        assert_abs_diff_eq!(r.x, centre + 0.3, epsilon = 1e-6);
    }

    // ---- mnbrak alone -----------------------------------------------------

    #[rstest]
    #[case::downhill(|x: f64| (x - 2.0).powi(2), 0.0, 1.0, 2.0)]
    #[case::uphill_start_is_swapped(|x: f64| (x - 2.0).powi(2), 6.0, 5.0, 2.0)]
    #[case::minimum_behind_start(|x: f64| (x + 10.0).powi(2), 0.0, 1.0, -10.0)]
    #[case::far_minimum_needs_growth_limit(|x: f64| (x - 1000.0).powi(2), 0.0, 1.0, 1000.0)]
    #[case::cosine_small_step(|x: f64| x.cos(), 0.0, 0.1, PI)]
    #[case::parabola_lands_inside(|x: f64| (x - 1.3).powi(2) + 0.1 * (x - 1.3).powi(4), 0.0, 1.0, 1.3)]
    fn bracket_contains_minimum(
        #[case] f: fn(f64) -> f64,
        #[case] a: f64,
        #[case] b: f64,
        #[case] x_star: f64,
    ) {
        let calls = Cell::new(0_u64);
        let br = bracket_minimum(
            |x| {
                calls.set(calls.get() + 1);
                f(x)
            },
            a,
            b,
        )
        .unwrap();
        assert_eq!(br.evaluations, calls.get());
        assert!(
            (br.b - br.a) * (br.c - br.b) > 0.0,
            "b not strictly between: {br:?}"
        );
        assert!(br.fb <= br.fa && br.fb <= br.fc, "not a bracket: {br:?}");
        assert!(
            br.a.min(br.c) <= x_star && x_star <= br.a.max(br.c),
            "{br:?}"
        );
        for (x, fx) in [(br.a, br.fa), (br.b, br.fb), (br.c, br.fc)] {
            assert_abs_diff_eq!(fx, f(x), epsilon = 0.0);
        }
    }

    #[test]
    fn bracket_of_unbounded_descent_terminates_finite() {
        // f = -x decreases forever; bracketing must stop (golden step
        // overflow) with finite abscissae instead of looping or making NaN.
        let br = bracket_minimum(|x| -x, 0.0, 1.0).unwrap();
        assert!([br.a, br.b, br.c].iter().all(|v| v.is_finite()), "{br:?}");
        assert!(br.fb > br.fc, "cannot be a true bracket: {br:?}");
    }

    #[rstest]
    #[case::all_infeasible(|_x: f64| INFEASIBLE)]
    #[case::all_nan(|_x: f64| f64::NAN)]
    #[case::all_infinite(|_x: f64| f64::INFINITY)]
    fn bracket_of_wall_stops_at_once(#[case] f: fn(f64) -> f64) {
        // Non-finite values count as INFEASIBLE, so a wall everywhere is a
        // flat function: fb <= fc at once, three evaluations, no NaN.
        let br = bracket_minimum(f, 0.0, 1.0).unwrap();
        assert_eq!(br.evaluations, 3);
        assert_eq!((br.a, br.b), (0.0, 1.0));
        assert_abs_diff_eq!(br.c, 1.0 + BRACKET_GOLD, epsilon = 1e-15);
        assert!([br.fa, br.fb, br.fc].iter().all(|&v| v >= INFEASIBLE));
    }

    // ---- powell -----------------------------------------------------------

    #[rstest]
    #[case::unit_steps([0.0, 0.0], [1.0, 1.0])]
    #[case::far_start_small_steps([-20.0, 15.0], [0.1, 0.1])]
    #[case::negative_unequal_steps([5.0, 5.0], [-2.0, 0.5])]
    fn rotated_quadratic_bowl(#[case] x0: [f64; 2], #[case] step: [f64; 2]) {
        let out = run(rotated_bowl, &x0, &step, &PowellSettings::default());
        assert_eq!(out.status, PowellStatus::Converged);
        // Powell stops when an iteration gains less than about
        // ftol |f| = 3e-10, so what is left is of that order; on the flattest
        // axis (eigenvalue 1) that is |x - x*| ~ sqrt(3e-10) = 2e-5. Allow 5x.
        for (xi, si) in out.x.iter().zip(BOWL_MIN) {
            assert_abs_diff_eq!(*xi, si, epsilon = 1e-4);
        }
        assert_abs_diff_eq!(out.cost, BOWL_FLOOR, epsilon = 1e-9);
        // On a quadratic, N = 2 iterations build a conjugate pair, after
        // which one more finds nothing left: a handful of iterations, where
        // cycling along the coordinate axes alone would need dozens.
        assert!(out.iterations <= 4, "{out:?}");
    }

    #[test]
    fn coordinate_search_alone_is_slower_on_rotated_bowl() {
        // Same bowl, but stopped before the direction update can act: after
        // one iteration (two axis-aligned line searches) we are still far
        // off, which is what makes the conjugate-direction update matter.
        let one = run(
            rotated_bowl,
            &[0.0, 0.0],
            &[1.0, 1.0],
            &PowellSettings {
                max_iterations: 1,
                ..PowellSettings::default()
            },
        );
        assert_eq!(one.status, PowellStatus::MaxIterations);
        assert!(one.cost - BOWL_FLOOR > 1e-2, "{one:?}");
    }

    #[test]
    fn rosenbrock_reaches_one_one() {
        let out = run(rosenbrock, &[-1.2, 1.0], &[1.0, 1.0], &settings(1e-12));
        assert_eq!(out.status, PowellStatus::Converged);
        // Each line minimum is only located to Brent's relative 2e-4, and
        // the curved valley is ill-conditioned (Hessian condition ~2500 at
        // the minimum), so the end point can sit ~1e-4 along the valley
        // while the cost is already tiny; 1e-3 leaves margin.
        assert_abs_diff_eq!(out.x[0], 1.0, epsilon = 1e-3);
        assert_abs_diff_eq!(out.x[1], 1.0, epsilon = 1e-3);
        assert!(out.cost < 1e-8, "{out:?}");
    }

    /// Exact counts, pinned. Another, independent implementation must match
    /// these bit for bit (spec section 6); they were cross-checked against a
    /// throwaway Python transcription of the same step-by-step description,
    /// which agreed on every count and on the final x to the last bit.
    #[rstest]
    #[case::rosenbrock(rosenbrock as fn(&[f64]) -> f64, [-1.2, 1.0], 1e-12, 200, 22, 719, PowellStatus::Converged)]
    #[case::rosenbrock_one_iteration(rosenbrock as fn(&[f64]) -> f64, [-1.2, 1.0], 1e-10, 1, 1, 22, PowellStatus::MaxIterations)]
    #[case::rotated_bowl(rotated_bowl as fn(&[f64]) -> f64, [0.0, 0.0], 1e-10, 200, 3, 119, PowellStatus::Converged)]
    #[case::boxed_bowl(boxed_bowl as fn(&[f64]) -> f64, [0.0, 0.0], 1e-10, 200, 4, 275, PowellStatus::Converged)]
    fn pinned_counts(
        #[case] f: fn(&[f64]) -> f64,
        #[case] x0: [f64; 2],
        #[case] ftol: f64,
        #[case] max_iterations: u32,
        #[case] iterations: u32,
        #[case] evaluations: u64,
        #[case] status: PowellStatus,
    ) {
        let s = PowellSettings {
            ftol,
            max_iterations,
            ..PowellSettings::default()
        };
        let out = run(f, &x0, &[1.0, 1.0], &s);
        assert_eq!(
            (out.iterations, out.evaluations, out.status),
            (iterations, evaluations, status)
        );
    }

    #[test]
    fn wall_minimum_found_from_inside() {
        let out = run(
            boxed_bowl,
            &[0.0, 0.0],
            &[1.0, 1.0],
            &PowellSettings::default(),
        );
        assert_eq!(out.status, PowellStatus::Converged);
        assert!(out.cost < INFEASIBLE);
        // Never outside the box: every reported point was evaluated, and
        // outside scores 1e30.
        assert!(out.x.iter().all(|v| v.abs() <= 2.0), "{out:?}");
        // The wall at x = 2 is approached by line searches that place their
        // minimum to Brent's relative 2e-4 of O(1) steps, so within ~4e-4 of
        // the wall; 1e-3 leaves margin.
        assert_abs_diff_eq!(out.x[0], 2.0, epsilon = 1e-3);
        assert_abs_diff_eq!(out.x[1], -1.0, epsilon = 1e-3);
    }

    #[rstest]
    #[case::outside_box(boxed_bowl as fn(&[f64]) -> f64, [3.0, 0.0])]
    #[case::nan_cost(|_x: &[f64]| f64::NAN, [0.0, 0.0])]
    #[case::above_wall(|_x: &[f64]| 2.0 * INFEASIBLE, [0.0, 0.0])]
    fn infeasible_start_stops_after_one_evaluation(
        #[case] f: fn(&[f64]) -> f64,
        #[case] x0: [f64; 2],
    ) {
        let out = run(f, &x0, &[1.0, 1.0], &PowellSettings::default());
        assert_eq!(out.status, PowellStatus::NoFeasibleStart);
        assert_eq!((out.iterations, out.evaluations), (0, 1));
        assert_eq!(out.x, x0.to_vec());
    }

    #[test]
    fn nan_outside_box_behaves_like_the_wall() {
        // Non-finite costs are read as INFEASIBLE, so the run is identical.
        let mut nan_box = |x: &[f64]| {
            if x.iter().all(|v| v.abs() <= 2.0) {
                boxed_bowl(x)
            } else {
                f64::NAN
            }
        };
        let s = PowellSettings::default();
        let with_nan = powell(
            &mut nan_box,
            &[0.0, 0.0],
            &[1.0, 1.0],
            &s,
            &mut NoopObserver,
        );
        let with_wall = run(boxed_bowl, &[0.0, 0.0], &[1.0, 1.0], &s);
        assert_eq!(with_nan.unwrap(), with_wall);
    }

    #[test]
    fn max_iterations_one_on_rosenbrock() {
        let s = PowellSettings {
            max_iterations: 1,
            ..PowellSettings::default()
        };
        let out = run(rosenbrock, &[-1.2, 1.0], &[1.0, 1.0], &s);
        assert_eq!(out.status, PowellStatus::MaxIterations);
        assert_eq!(out.iterations, 1);
        assert_abs_diff_eq!(out.cost, rosenbrock(&out.x), epsilon = 0.0);
    }

    #[test]
    fn cost_tolerance_floor_stops_on_its_own() {
        // With ftol = 0 the relative test only fires once an iteration gains
        // less than 1e-25, so a run that stops while still gaining must have
        // been stopped by the absolute floor.
        let floor = 1e-6;
        let s = PowellSettings {
            ftol: 0.0,
            cost_tolerance: floor,
            max_iterations: 200,
        };
        let mut costs = Vec::new();
        let mut observer = |r: &IterationReport<'_>| {
            costs.push(r.cost);
            ControlFlow::Continue(())
        };
        let mut f = rosenbrock;
        let out = powell(&mut f, &[-1.2, 1.0], &[1.0, 1.0], &s, &mut observer).unwrap();
        assert_eq!(out.status, PowellStatus::Converged);
        assert!(out.cost <= floor, "{out:?}");
        let before = costs[costs.len() - 2];
        assert!(
            before > floor,
            "stopped at the first iteration under the floor"
        );
        assert!(before - out.cost > 1e-25, "still gaining when stopped");
        // And it stops earlier than the run held to the default floor.
        let tight = run(
            rosenbrock,
            &[-1.2, 1.0],
            &[1.0, 1.0],
            &PowellSettings {
                cost_tolerance: 1e-14,
                ..s
            },
        );
        assert!(out.iterations < tight.iterations, "{out:?} vs {tight:?}");
    }

    #[test]
    fn observer_cancels_after_iteration_two() {
        let mut seen = Vec::new();
        let calls = Cell::new(0_u64);
        let mut f = |x: &[f64]| {
            calls.set(calls.get() + 1);
            rosenbrock(x)
        };
        let mut observer = |r: &IterationReport<'_>| {
            seen.push((r.iteration, r.evaluations, r.cost));
            assert_eq!(r.evaluations, calls.get());
            assert_abs_diff_eq!(r.cost, rosenbrock(r.x), epsilon = 0.0);
            if r.iteration == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let out = powell(
            &mut f,
            &[-1.2, 1.0],
            &[1.0, 1.0],
            &settings(1e-12),
            &mut observer,
        )
        .unwrap();
        assert_eq!(out.status, PowellStatus::Cancelled);
        assert_eq!(out.iterations, 2);
        assert_eq!(seen.len(), 2);
        assert_eq!((seen[0].0, seen[1].0), (1, 2));
        assert!(seen[1].2 < seen[0].2, "cost decreases: {seen:?}");
        assert_eq!(out.evaluations, seen[1].1);
    }

    #[rstest]
    #[case::rosenbrock(rosenbrock as fn(&[f64]) -> f64, [-1.2, 1.0], 200)]
    #[case::rosenbrock_capped(rosenbrock as fn(&[f64]) -> f64, [-1.2, 1.0], 3)]
    #[case::rotated_bowl(rotated_bowl as fn(&[f64]) -> f64, [4.0, 4.0], 200)]
    #[case::boxed_bowl(boxed_bowl as fn(&[f64]) -> f64, [-1.0, 1.5], 200)]
    #[case::infeasible(boxed_bowl as fn(&[f64]) -> f64, [9.0, 9.0], 200)]
    fn evaluations_equal_actual_calls(
        #[case] f: fn(&[f64]) -> f64,
        #[case] x0: [f64; 2],
        #[case] max_iterations: u32,
    ) {
        let calls = Cell::new(0_u64);
        let mut counted = |x: &[f64]| {
            calls.set(calls.get() + 1);
            f(x)
        };
        let s = PowellSettings {
            max_iterations,
            ..PowellSettings::default()
        };
        let out = powell(&mut counted, &x0, &[1.0, 1.0], &s, &mut NoopObserver).unwrap();
        assert_eq!(out.evaluations, calls.get());
    }

    #[test]
    fn three_dimensional_separable_bowl() {
        let mut f = |x: &[f64]| {
            (x[0] - 1.0).powi(2) + 4.0 * (x[1] + 2.0).powi(2) + 9.0 * (x[2] - 0.5).powi(2)
        };
        let out = powell(
            &mut f,
            &[0.0, 0.0, 0.0],
            &[0.5, 0.5, 0.5],
            &PowellSettings::default(),
            &mut NoopObserver,
        )
        .unwrap();
        assert_eq!(out.status, PowellStatus::Converged);
        // The axes are the eigenvectors, so the initial directions are
        // already conjugate and Brent's parabolic step is exact on a
        // quadratic: one sweep lands on x* and the absolute floor stops it.
        assert!(out.iterations <= 2, "{out:?}");
        assert!(out.cost <= 1e-14, "{out:?}");
        // cost <= 1e-14 bounds |x - x*| by sqrt(1e-14 / 1) = 1e-7 on the
        // flattest axis (curvature 1); 1e-6 for margin.
        for (xi, si) in out.x.iter().zip([1.0, -2.0, 0.5]) {
            assert_abs_diff_eq!(*xi, si, epsilon = 1e-6);
        }
    }

    #[test]
    fn brent_failure_inside_powell_stops_at_best_point() {
        // Same starvation as the 1-D test: with a zero line tolerance the
        // line minimum near s = 1e7 can never be bracketed finely enough.
        let mut f = |x: &[f64]| (x[0] - 1e7 - 0.3).powi(2);
        let out = run_powell(
            &mut f,
            &[0.0],
            &[1.0],
            &PowellSettings::default(),
            &mut NoopObserver,
            0.0,
        )
        .unwrap();
        assert_eq!(out.status, PowellStatus::BrentMaxIterations);
        assert_eq!(out.iterations, 1);
        assert_abs_diff_eq!(out.x[0], 1e7 + 0.3, epsilon = 1e-6);
        assert_abs_diff_eq!(out.cost, f(&out.x), epsilon = 1e-12);
    }

    // ---- validation -------------------------------------------------------

    #[rstest]
    #[case::empty_x0(vec![], vec![], PowellSettings::default(), "x0")]
    #[case::nan_x0(vec![0.0, f64::NAN], vec![1.0, 1.0], PowellSettings::default(), "x0[1]")]
    #[case::step_too_short(vec![0.0, 0.0], vec![1.0], PowellSettings::default(), "initial_step")]
    #[case::step_too_long(vec![0.0], vec![1.0, 1.0], PowellSettings::default(), "initial_step")]
    #[case::zero_step(vec![0.0, 0.0], vec![1.0, 0.0], PowellSettings::default(), "initial_step[1]")]
    #[case::infinite_step(vec![0.0, 0.0], vec![f64::INFINITY, 1.0], PowellSettings::default(), "initial_step[0]")]
    #[case::nan_ftol(vec![0.0], vec![1.0], PowellSettings { ftol: f64::NAN, ..PowellSettings::default() }, "settings.ftol")]
    #[case::negative_ftol(vec![0.0], vec![1.0], PowellSettings { ftol: -1e-3, ..PowellSettings::default() }, "settings.ftol")]
    #[case::nan_cost_tolerance(vec![0.0], vec![1.0], PowellSettings { cost_tolerance: f64::NAN, ..PowellSettings::default() }, "settings.cost_tolerance")]
    #[case::zero_iterations(vec![0.0], vec![1.0], PowellSettings { max_iterations: 0, ..PowellSettings::default() }, "settings.max_iterations")]
    fn bad_input_is_a_typed_error(
        #[case] x0: Vec<f64>,
        #[case] step: Vec<f64>,
        #[case] s: PowellSettings,
        #[case] field: &str,
    ) {
        let calls = Cell::new(0_u64);
        let mut f = |x: &[f64]| {
            calls.set(calls.get() + 1);
            x.iter().map(|v| v * v).sum()
        };
        let err = powell(&mut f, &x0, &step, &s, &mut NoopObserver).unwrap_err();
        let message = err.to_string();
        assert!(
            message.starts_with(field),
            "{message:?} should name {field}"
        );
        assert_eq!(calls.get(), 0, "nothing is evaluated on bad input");
        let expected_variant = match field {
            "x0" => matches!(err, OptimError::EmptyStart),
            "x0[1]" => matches!(err, OptimError::NonFiniteStart { index: 1, .. }),
            "initial_step" => matches!(err, OptimError::StepLengthMismatch { .. }),
            "initial_step[0]" => matches!(err, OptimError::BadStep { index: 0, .. }),
            "initial_step[1]" => matches!(err, OptimError::BadStep { index: 1, .. }),
            "settings.ftol" => matches!(err, OptimError::BadFtol { .. }),
            "settings.cost_tolerance" => matches!(err, OptimError::BadCostTolerance { .. }),
            "settings.max_iterations" => matches!(err, OptimError::ZeroMaxIterations),
            _ => false,
        };
        assert!(expected_variant, "{err:?}");
    }

    #[rstest]
    #[case::nan_a(f64::NAN, 1.0)]
    #[case::infinite_b(0.0, f64::INFINITY)]
    #[case::equal(1.0, 1.0)]
    #[case::overflowing_golden_step(-1e308, 1e308)]
    fn bad_bracket_start_is_a_typed_error(#[case] a: f64, #[case] b: f64) {
        let err = bracket_minimum(|x| x * x, a, b).unwrap_err();
        assert!(matches!(
            err,
            OptimError::NonFiniteAbscissa { .. } | OptimError::BadInitialInterval { .. }
        ));
    }

    #[rstest]
    #[case::nan_ax(f64::NAN, 1.0, 2.0, 2e-4)]
    #[case::outside(0.0, 3.0, 2.0, 2e-4)]
    #[case::negative_tol(0.0, 1.0, 2.0, -1.0)]
    #[case::nan_tol(0.0, 1.0, 2.0, f64::NAN)]
    fn bad_brent_input_is_a_typed_error(
        #[case] ax: f64,
        #[case] bx: f64,
        #[case] cx: f64,
        #[case] tol: f64,
    ) {
        let err = brent_minimize(|x| x * x, ax, bx, cx, tol).unwrap_err();
        assert!(matches!(
            err,
            OptimError::NonFiniteAbscissa { .. }
                | OptimError::NotBracketed { .. }
                | OptimError::BadLineTolerance { .. }
        ));
    }
}
