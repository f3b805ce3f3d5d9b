//! The consistency constraint: the nearest physically consistent β to an estimate.
//!
//! "Nearest" is measured in the estimate's own uncertainty, Σ ((β_i − β̂_i)/σ_i)², so parameters that
//! the data pin down move least. The constraints are those [`Consistency`](super::consistency::Consistency)
//! checks: β1, β2 > 0; β4, β5 ≥ 0; friction β6…β9 ≥ 0; and det D(q2) = β1 β2 − β3² cos² q2 > 0 at every
//! visited knee angle, i.e. β1 β2 − c β3² ≥ δ with c the largest visited cos² q2.
//!
//! The bounds on β1, β2, β4…β9 are separable, so with a diagonal weight the weighted projection onto
//! them is the clamp. The determinant constraint couples β1, β2, β3; its weighted projection has a
//! closed form for each value of the Lagrange multiplier μ (stationarity gives a 2×2 linear system for
//! β1, β2 and β3 = β̂3 / (1 + 2 μ c σ3²)), and g(μ) = β1 β2 − c β3² − δ increases with μ from g(0) < 0, so
//! μ is found by bisection. Written here because it is a 3-variable problem with a known structure; a
//! general QP/NLP crate would be heavier than the problem.

use super::prepare::Prepared;
use crate::model::leg::{Beta, N_BETA};

/// Relative margins kept inside the feasible set (so the result passes the strict checks).
const MARGIN: f64 = 1e-6;

/// The largest cos² q2 over the knee angles visited in `data`.
pub fn max_cos2(data: &Prepared) -> f64 {
    data.q2
        .iter()
        .map(|q| q.cos().powi(2))
        .fold(0.0f64, f64::max)
}

/// The nearest consistent β to `beta` in the metric of `sigma` (σ ≤ 0 or non-finite is treated as
/// a relative 1 % of |β|), for knee angles with largest cos² q2 = `c`. Returns the constrained β and
/// whether anything changed.
pub fn constrain(beta: &Beta, sigma: &Beta, c: f64) -> (Beta, bool) {
    let s: [f64; N_BETA] = std::array::from_fn(|i| {
        let x = sigma[i];
        if x.is_finite() && x > 0.0 {
            x
        } else {
            (beta[i].abs() * 0.01).max(1e-12)
        }
    });
    let mut b = *beta;
    let scale = beta[0].abs().max(beta[1].abs()).max(1e-9);
    // Separable bounds.
    for i in [0usize, 1] {
        b[i] = b[i].max(MARGIN * scale);
    }
    for i in 3..N_BETA {
        b[i] = b[i].max(0.0);
    }
    // The determinant over the visited range.
    let delta = MARGIN * b[0] * b[1];
    let g = |x: &Beta| x[0] * x[1] - c * x[2] * x[2] - delta;
    if g(&b) < 0.0 {
        let (a, bb, d) = (b[0], b[1], b[2]);
        let (s1, s2, s3) = (s[0] * s[0], s[1] * s[1], s[2] * s[2]);
        let at = |mu: f64| {
            let det = 1.0 - mu * mu * s1 * s2;
            let mut x = b;
            x[0] = (a + mu * s1 * bb) / det;
            x[1] = (bb + mu * s2 * a) / det;
            x[2] = d / (1.0 + 2.0 * mu * c * s3);
            x
        };
        // μ < 1/(σ1 σ2) keeps the 2×2 system positive definite; g grows without bound towards it.
        let mut lo = 0.0;
        let mut hi = 1.0 / (s[0] * s[1]) * (1.0 - 1e-12);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if g(&at(mid)) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        b = at(hi);
    }
    let changed = b.iter().zip(beta.iter()).any(|(x, y)| x != y);
    (b, changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beta(x: [f64; N_BETA]) -> Beta {
        Beta::from(x)
    }

    #[test]
    fn consistent_estimates_are_left_alone() {
        let b = beta([0.1, 0.02, 0.03, 0.4, 0.1, 0.003, 0.03, 0.003, 0.02]);
        let (c, changed) = constrain(&b, &beta([1e-4; N_BETA]), 1.0);
        assert!(!changed);
        assert_eq!(c, b);
    }

    #[test]
    fn negative_friction_is_clamped_and_nothing_else_moves() {
        let b = beta([0.1, 0.02, 0.03, 0.4, 0.1, -0.001, 0.03, 0.003, -0.02]);
        let (c, changed) = constrain(&b, &beta([1e-4; N_BETA]), 1.0);
        assert!(changed);
        assert_eq!(c[5], 0.0);
        assert_eq!(c[8], 0.0);
        for i in [0, 1, 2, 3, 4, 6, 7] {
            assert_eq!(c[i], b[i]);
        }
    }

    #[test]
    fn an_indefinite_inertia_is_projected_onto_the_boundary_optimally() {
        // β1 β2 − β3² < 0 at cos² = 1.
        let b = beta([0.02, 0.02, 0.03, 0.4, 0.1, 0.0, 0.03, 0.0, 0.02]);
        let sigma = beta([0.001, 0.004, 0.002, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3]);
        let (c, changed) = constrain(&b, &sigma, 1.0);
        assert!(changed);
        let det = c[0] * c[1] - c[2] * c[2];
        assert!(det > 0.0 && det < 1e-6, "on the boundary: {det}");
        // Optimality: no feasible point nearby on the boundary is closer in the σ metric.
        let dist = |x: &[f64; 3]| {
            (0..3)
                .map(|i| ((x[i] - b[i]) / sigma[i]).powi(2))
                .sum::<f64>()
        };
        let best = dist(&[c[0], c[1], c[2]]);
        for k in 0..2000 {
            let t = k as f64 / 2000.0;
            // Boundary points parametrized by β1 and β3: β2 = β3² / β1 (+ margin).
            let b1 = 0.01 + 0.04 * t;
            for b3 in [c[2] * 0.98, c[2], c[2] * 1.02] {
                let b2 = b3 * b3 / b1 * (1.0 + 2e-6);
                assert!(dist(&[b1, b2, b3]) >= best * (1.0 - 1e-6), "t = {t}");
            }
        }
        // The other parameters are untouched.
        for i in 3..N_BETA {
            assert_eq!(c[i], b[i]);
        }
    }
}
