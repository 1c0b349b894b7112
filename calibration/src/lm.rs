//! A small dense Levenberg–Marquardt solver on nalgebra, shared by the intrinsic calibration, PnP
//! and the bundle adjustment.
//!
//! Own code rather than the `levenberg-marquardt` crate: its current release (0.15) is built on
//! nalgebra 0.34, and the workspace is on 0.35, whose matrix types it cannot take. The problems here
//! are small (under a few hundred parameters), so a dense normal-equation step with Marquardt's
//! diagonal scaling is enough; Jacobians default to central differences.

use nalgebra::{DMatrix, DVector};

/// A nonlinear least-squares problem: minimise `sum(r_i(p)^2)`.
pub trait LeastSquares {
    /// Number of residuals.
    fn residual_count(&self) -> usize;
    /// The residuals at `p`.
    fn residuals(&self, p: &DVector<f64>) -> DVector<f64>;
    /// The Jacobian d(residuals)/d(p); central differences unless overridden.
    fn jacobian(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let n = p.len();
        let mut j = DMatrix::zeros(self.residual_count(), n);
        let mut q = p.clone();
        for k in 0..n {
            let h = 1e-6 * p[k].abs().max(1e-3);
            q[k] = p[k] + h;
            let rp = self.residuals(&q);
            q[k] = p[k] - h;
            let rm = self.residuals(&q);
            q[k] = p[k];
            j.set_column(k, &((rp - rm) / (2.0 * h)));
        }
        j
    }
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    /// Most iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Stop when the relative decrease of the cost falls below this.
    pub cost_tolerance: f64,
    /// Stop when the step is this small relative to the parameters.
    pub step_tolerance: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions { max_iterations: 200, cost_tolerance: 1e-12, step_tolerance: 1e-12 }
    }
}

/// What the solver found.
#[derive(Debug, Clone)]
pub struct LmResult {
    /// The parameters at the minimum.
    pub params: DVector<f64>,
    /// Sum of squared residuals there.
    pub cost: f64,
    /// Sum of squared residuals at the start.
    pub initial_cost: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// Minimises the problem from `p0`.
pub fn minimize<P: LeastSquares + ?Sized>(problem: &P, p0: DVector<f64>, opts: &LmOptions) -> LmResult {
    let mut p = p0;
    let mut r = problem.residuals(&p);
    let mut cost = r.norm_squared();
    let initial_cost = cost;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut j = problem.jacobian(&p);
    while iterations < opts.max_iterations {
        iterations += 1;
        let jt = j.transpose();
        let jtj = &jt * &j;
        let g = &jt * &r;
        let mut accepted = false;
        let mut step_small = false;
        // Try increasing damping until a step lowers the cost.
        for _ in 0..12 {
            let mut a = jtj.clone();
            for k in 0..a.nrows() {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = -chol.solve(&g);
            if delta.norm() <= opts.step_tolerance * (p.norm() + opts.step_tolerance) {
                step_small = true;
                break;
            }
            let pn = &p + &delta;
            let rn = problem.residuals(&pn);
            let cn = rn.norm_squared();
            if cn.is_finite() && cn < cost {
                let rel = (cost - cn) / cost.max(1e-300);
                p = pn;
                r = rn;
                cost = cn;
                lambda = (lambda * 0.3).max(1e-12);
                accepted = true;
                if rel < opts.cost_tolerance {
                    step_small = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted || step_small || cost == 0.0 {
            break;
        }
        j = problem.jacobian(&p);
    }
    LmResult { params: p, cost, initial_cost, iterations }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = (10 (y - x^2), 1 - x); minimum at (1, 1).
    struct Rosenbrock;
    impl LeastSquares for Rosenbrock {
        fn residual_count(&self) -> usize {
            2
        }
        fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
            DVector::from_vec(vec![10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]])
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let r = minimize(&Rosenbrock, DVector::from_vec(vec![-1.2, 1.0]), &LmOptions::default());
        assert!((r.params[0] - 1.0).abs() < 1e-6 && (r.params[1] - 1.0).abs() < 1e-6, "{}", r.params);
        assert!(r.cost < 1e-12 && r.initial_cost > 1.0);
    }
}
