//! A safeguarded Newton–Broyden root finder for two equations in two
//! unknowns inside a box: the faster solver beside the heritage Powell
//! (docs/MODEL.md §13.1). It knows nothing of rockets; [`crate::design`] hands
//! it the scaled separation errors.
//!
//! The method, for residuals e(x) (merit J = |e|^2):
//! 1. Jacobian: supplied (a warm start, e.g. the nominal design's) or by
//!    forward differences with steps `fd_step`.
//! 2. Each iteration solves B dx = -e; the step is shortened so that no
//!    component exceeds `max_step` and the point stays in the box (a point
//!    on a bound is inside).
//! 3. Backtracking: x + t dx is accepted when J falls by the Armijo
//!    fraction, J(x + t dx) <= (1 - 1e-4 t) J(x), trying t = 1, 1/2, …
//!    (at most `max_backtracks` halvings). An infeasible trial (J = 1e30)
//!    is a failed trial.
//! 4. On acceptance B gets Broyden's rank-one update
//!    B += (de - B dx) dx^T / (dx^T dx).
//! 5. When the step fails (no decrease, or B singular) with a Broyden
//!    Jacobian, B is rebuilt by forward differences at x and the
//!    iteration retried; with a fresh Jacobian the solve stops, reporting
//!    why.
//!
//! Converged when J <= `tolerance` (the same absolute floor Powell uses).

use super::optim::INFEASIBLE;

/// Settings of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    /// Stop when J = |e|^2 <= this.
    pub tolerance: f64,
    /// Most iterations (accepted steps).
    pub max_iterations: u32,
    /// Forward-difference step per unknown.
    pub fd_step: [f64; 2],
    /// Largest |dx| per unknown in one step.
    pub max_step: [f64; 2],
    /// Box: [lo, hi] per unknown.
    pub bounds: [[f64; 2]; 2],
    /// Most step halvings per iteration.
    pub max_backtracks: u32,
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewtonStatus {
    /// J <= tolerance.
    Converged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No decrease along a fresh Newton step (a local minimum of J that is
    /// not a root, or noise).
    LineSearchFailed,
    /// A fresh finite-difference Jacobian is singular.
    SingularJacobian,
    /// The iterate is on a bound and the Newton step points out of the
    /// box: the root lies outside the bounds.
    RootOutsideBounds,
    /// The starting point is infeasible or outside the box.
    InfeasibleStart,
}

/// The result of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOutcome {
    /// How it ended.
    pub status: NewtonStatus,
    /// Best point (the last accepted).
    pub x: [f64; 2],
    /// Residuals there.
    pub e: [f64; 2],
    /// J there.
    pub cost: f64,
    /// Accepted steps.
    pub iterations: u32,
    /// Residual evaluations (finite differences included).
    pub evaluations: u64,
    /// Finite-difference Jacobians built.
    pub jacobians: u32,
    /// The Jacobian at the end (a warm start for a neighbouring problem).
    pub jacobian: [[f64; 2]; 2],
}

fn merit(e: &[f64; 2]) -> f64 {
    e[0] * e[0] + e[1] * e[1]
}

fn inside(x: &[f64; 2], b: &[[f64; 2]; 2]) -> bool {
    x.iter().zip(b).all(|(v, b)| *v >= b[0] && *v <= b[1])
}

/// Solve B dx = -e by Cramer's rule; `None` when B is singular relative to
/// its own size.
fn newton_step(b: &[[f64; 2]; 2], e: &[f64; 2]) -> Option<[f64; 2]> {
    let det = b[0][0] * b[1][1] - b[0][1] * b[1][0];
    let scale = (b[0][0].abs() + b[0][1].abs()) * (b[1][0].abs() + b[1][1].abs());
    if !det.is_finite() || scale == 0.0 || det.abs() <= 1e-13 * scale {
        return None;
    }
    Some([
        -(e[0] * b[1][1] - e[1] * b[0][1]) / det,
        -(b[0][0] * e[1] - b[1][0] * e[0]) / det,
    ])
}

/// Solve e(x) = 0 from `x0`. `residuals` returns `None` for an infeasible
/// point (a failed run). `jacobian0` warm-starts B (rows: residuals,
/// columns: unknowns).
pub fn solve<F>(
    mut residuals: F,
    x0: [f64; 2],
    jacobian0: Option<[[f64; 2]; 2]>,
    settings: &NewtonSettings,
) -> NewtonOutcome
where
    F: FnMut(&[f64; 2]) -> Option<[f64; 2]>,
{
    let evaluations = std::cell::Cell::new(0u64);
    let mut eval = |x: &[f64; 2]| -> Option<[f64; 2]> {
        evaluations.set(evaluations.get() + 1);
        if !inside(x, &settings.bounds) {
            return None;
        }
        residuals(x).filter(|e| e.iter().all(|v| v.is_finite()))
    };
    let mut outcome = NewtonOutcome {
        status: NewtonStatus::InfeasibleStart,
        x: x0,
        e: [f64::NAN; 2],
        cost: INFEASIBLE,
        iterations: 0,
        evaluations: 0,
        jacobians: 0,
        jacobian: jacobian0.unwrap_or([[0.0; 2]; 2]),
    };
    let Some(mut e) = eval(&x0) else {
        outcome.evaluations = evaluations.get();
        return outcome;
    };
    let mut x = x0;
    let mut j = merit(&e);
    let mut jacobians = 0u32;

    let (mut b, mut fresh) = match jacobian0 {
        Some(b) => (b, false),
        None => {
            jacobians += 1;
            match forward_differences(&mut eval, &x, &e, &settings.fd_step) {
                Some(b) => (b, true),
                None => {
                    outcome.status = NewtonStatus::SingularJacobian;
                    outcome.x = x;
                    outcome.e = e;
                    outcome.cost = j;
                    outcome.evaluations = evaluations.get();
                    outcome.jacobians = jacobians;
                    return outcome;
                }
            }
        }
    };
    let mut iterations = 0u32;
    let status = loop {
        if j <= settings.tolerance {
            break NewtonStatus::Converged;
        }
        if iterations >= settings.max_iterations {
            break NewtonStatus::MaxIterations;
        }
        let step = newton_step(&b, &e).ok_or(NewtonStatus::SingularJacobian);
        let accepted = step.and_then(|mut dx| {
            // Limit the step, then keep it in the box.
            let mut s = 1.0f64;
            for (d, m) in dx.iter().zip(&settings.max_step) {
                if d.abs() > *m {
                    s = s.min(m / d.abs());
                }
            }
            for k in 0..2 {
                let target = x[k] + s * dx[k];
                let [lo, hi] = settings.bounds[k];
                if target > hi {
                    s = s.min((hi - x[k]) / dx[k]);
                } else if target < lo {
                    s = s.min((lo - x[k]) / dx[k]);
                }
            }
            if s <= 0.0 {
                return Err(NewtonStatus::RootOutsideBounds);
            }
            dx = [s * dx[0], s * dx[1]];
            let mut t = 1.0;
            for _ in 0..=settings.max_backtracks {
                let xt = [x[0] + t * dx[0], x[1] + t * dx[1]];
                if let Some(et) = eval(&xt) {
                    let jt = merit(&et);
                    if jt <= (1.0 - 1e-4 * t) * j {
                        return Ok((xt, et, jt));
                    }
                }
                t *= 0.5;
            }
            Err(NewtonStatus::LineSearchFailed)
        });
        match accepted {
            Ok((xn, en, jn)) => {
                let dx = [xn[0] - x[0], xn[1] - x[1]];
                let de = [en[0] - e[0], en[1] - e[1]];
                let dd = dx[0] * dx[0] + dx[1] * dx[1];
                if dd > 0.0 {
                    for r in 0..2 {
                        let resid = de[r] - (b[r][0] * dx[0] + b[r][1] * dx[1]);
                        for c in 0..2 {
                            b[r][c] += resid * dx[c] / dd;
                        }
                    }
                }
                x = xn;
                e = en;
                j = jn;
                fresh = false;
                iterations += 1;
            }
            Err(why) if fresh => break why,
            Err(_) => {
                jacobians += 1;
                match forward_differences(&mut eval, &x, &e, &settings.fd_step) {
                    Some(nb) => {
                        b = nb;
                        fresh = true;
                    }
                    None => break NewtonStatus::SingularJacobian,
                }
            }
        }
    };
    NewtonOutcome {
        status,
        x,
        e,
        cost: j,
        iterations,
        evaluations: evaluations.get(),
        jacobians,
        jacobian: b,
    }
}

/// Forward differences at x (rows: residuals, columns: unknowns); a step
/// that fails (`eval` gives `None`, e.g. outside the box) is taken
/// backwards instead. `None` when neither direction is feasible.
pub fn forward_differences<F>(
    eval: &mut F,
    x: &[f64; 2],
    e: &[f64; 2],
    steps: &[f64; 2],
) -> Option<[[f64; 2]; 2]>
where
    F: FnMut(&[f64; 2]) -> Option<[f64; 2]>,
{
    let mut b = [[0.0; 2]; 2];
    for k in 0..2 {
        let mut found = None;
        for h in [steps[k], -steps[k]] {
            let mut xp = *x;
            xp[k] += h;
            if let Some(ep) = eval(&xp) {
                found = Some((h, ep));
                break;
            }
        }
        let (h, ep) = found?;
        for r in 0..2 {
            b[r][k] = (ep[r] - e[r]) / h;
        }
    }
    Some(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> NewtonSettings {
        NewtonSettings {
            tolerance: 1e-24,
            max_iterations: 50,
            fd_step: [1e-7, 1e-7],
            max_step: [10.0, 10.0],
            bounds: [[-10.0, 10.0], [-10.0, 10.0]],
            max_backtracks: 30,
        }
    }

    /// A linear system is solved in one step from a finite-difference
    /// Jacobian (exact for a linear map at any step; a unit step keeps the
    /// round-off at 1e-16): the root (1, -2) of e = A x - b, to 1e-12.
    #[test]
    fn linear_system_in_one_step() {
        let f = |x: &[f64; 2]| Some([3.0 * x[0] + x[1] - 1.0, x[0] - 2.0 * x[1] - 5.0]);
        let s = NewtonSettings {
            fd_step: [1.0, 1.0],
            ..settings()
        };
        let out = solve(f, [0.0, 0.0], None, &s);
        assert_eq!(out.status, NewtonStatus::Converged);
        assert_eq!(out.iterations, 1);
        assert!(
            (out.x[0] - 1.0).abs() < 1e-12 && (out.x[1] + 2.0).abs() < 1e-12,
            "{:?}",
            out.x
        );
    }

    /// Rosenbrock's root problem e = (10 (x2 - x1^2), 1 - x1) from the
    /// classic start (-1.2, 1): the root is (1, 1). Needs the line search
    /// (the full first step overshoots).
    #[test]
    fn rosenbrock_root() {
        let f = |x: &[f64; 2]| Some([10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]]);
        let out = solve(f, [-1.2, 1.0], None, &settings());
        assert_eq!(out.status, NewtonStatus::Converged, "{out:?}");
        assert!(
            (out.x[0] - 1.0).abs() < 1e-10 && (out.x[1] - 1.0).abs() < 1e-10,
            "{:?}",
            out.x
        );
    }

    /// Broyden from a wrong warm-start Jacobian still converges (it
    /// refreshes by finite differences when the update misleads it), and
    /// a good warm start saves the finite-difference evaluations.
    #[test]
    fn warm_start_jacobian() {
        let f = |x: &[f64; 2]| {
            Some([
                x[0].exp() - 2.0 + 0.1 * x[1],
                x[1] * x[1] * x[1] + x[1] - 0.5 * x[0],
            ])
        };
        let cold = solve(f, [0.0, 0.0], None, &settings());
        assert_eq!(cold.status, NewtonStatus::Converged);
        let warm = solve(f, [0.0, 0.0], Some(cold.jacobian), &settings());
        assert_eq!(warm.status, NewtonStatus::Converged);
        assert!(
            warm.evaluations < cold.evaluations,
            "{} vs {}",
            warm.evaluations,
            cold.evaluations
        );
        let wrong = solve(f, [0.0, 0.0], Some([[-1.0, 0.0], [0.0, -1.0]]), &settings());
        assert_eq!(wrong.status, NewtonStatus::Converged, "{wrong:?}");
        assert!(wrong.jacobians >= 1);
        for o in [cold, warm, wrong] {
            assert!((o.x[0] - cold.x[0]).abs() < 1e-9 && (o.x[1] - cold.x[1]).abs() < 1e-9);
        }
    }

    /// The iterates never leave the box, even when the root lies outside
    /// it: the solve ends on the bound without converging.
    #[test]
    fn bounds_hold() {
        let mut seen = Vec::new();
        let f = |x: &[f64; 2]| {
            seen.push(*x);
            Some([x[0] - 20.0, x[1]])
        };
        let out = solve(f, [0.0, 0.0], None, &settings());
        assert_ne!(out.status, NewtonStatus::Converged);
        assert!(
            seen.iter().all(|x| x[0] <= 10.0 && x[0] >= -10.0),
            "{seen:?}"
        );
        assert!((out.x[0] - 10.0).abs() < 1e-12, "{:?}", out.x);
    }

    /// A residual with no root (a minimum of |e|^2 at 0 with J = 1) stops
    /// with a line-search failure, and an infeasible start is reported.
    #[test]
    fn failures_are_reported() {
        let f = |x: &[f64; 2]| Some([x[0] * x[0] + 1.0, x[1]]);
        let out = solve(f, [0.5, 0.0], None, &settings());
        assert!(
            matches!(
                out.status,
                NewtonStatus::LineSearchFailed | NewtonStatus::SingularJacobian
            ),
            "{out:?}"
        );
        assert!(out.cost >= 1.0);
        let g = |_: &[f64; 2]| None;
        assert_eq!(
            solve(g, [0.0, 0.0], None, &settings()).status,
            NewtonStatus::InfeasibleStart
        );
    }
}
