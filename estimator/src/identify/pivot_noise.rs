//! The pivot row's noise level, chosen by the marginal likelihood.
//!
//! The pivot has no sensor of torque: its row is the pivot's equation of motion, and its residual
//! is whatever the model and the discretization leave there (a process noise). Its level σ_p sets
//! how closely the latent q1 must follow the dynamics and how much of the accelerometer's noise it
//! may follow instead. The joint likelihood over (q1, β, σ_p) cannot choose it (the latent q1 can
//! satisfy the row exactly, and σ_p falls to zero); the marginal one can, because integrating q1
//! out charges every unit of freedom the row gives up:
//!
//! −ln p(data | β, σ_p) ≈ ½χ²(q̂1, β; σ_p) + (n_p/2)·ln σ_p² + [Laplace terms](super::marginal)
//!
//! with n_p the pivot-row samples (the normalization of their density, which the joint cost leaves
//! out as a constant at a fixed σ_p). Borrowing the knee torque's level instead overstated it
//! about threefold on the test sessions and biased the pivot inertia where the pivot hardly
//! accelerates (docs/identification-methods.md, "The pivot row's noise level").
//!
//! [`ml_latent_at_chosen_pivot`] is the `ml_latent` method of `leg identify`.
//!
//! The search: marginal fits at σ_knee·2^−j, j = 0, 1, …, each warm-started from the last, until
//! the marginal NLL has risen past its smallest value (at most [`MAX_HALVINGS`] halvings; up to
//! [`MAX_DOUBLINGS`] doublings instead where the first halving is worse), then one fit at the
//! vertex of the parabola in ln σ_p through the best grid point and its neighbours.

use super::error::IdentifyError;
use super::estimate::Estimate;
use super::latent::{
    ExtraColumns, LatentFit, LatentSettings, LatentStart, ml_latent, ml_latent_extended,
    noise_levels,
};
use super::prepare::Prepared;
use crate::model::leg::N_BETA;

/// Globals of the plain latent ML: β1…β9 and the gyro bias.
const NG: usize = N_BETA + 1;

/// Most halvings of σ_p below the knee torque's level. Where the model fits, the marginal NLL
/// falls towards the strong-constraint limit (the pivot row exact) as σ_p shrinks and flattens
/// out: on the test sessions it changed by less than 1 over the last two halvings.
pub const MAX_HALVINGS: usize = 7;
/// Most doublings above it.
pub const MAX_DOUBLINGS: usize = 3;

/// The chosen pivot noise level and the marginal fit there.
#[derive(Debug, Clone, PartialEq)]
pub struct PivotSigmaChoice {
    /// σ_p [N·m].
    pub sigma_nm: f64,
    /// The knee torque's noise level it started from [N·m].
    pub knee_sigma_nm: f64,
    /// (σ_p, marginal negative log-likelihood) of every fit, in the order fitted.
    pub trials: Vec<(f64, f64)>,
    /// The marginal fit at σ_p.
    pub fit: LatentFit,
}

/// The marginal negative log-likelihood of a marginal fit at pivot noise `sigma` (up to a
/// constant common to every σ_p on the same data).
fn marginal_nll(fit: &LatentFit, sigma: f64) -> f64 {
    let pivot_samples = fit.samples as f64;
    fit.cost() + 0.5 * pivot_samples * (sigma * sigma).ln()
}

/// Choose the pivot row's noise level of `p` by the marginal likelihood (module doc) with the
/// other settings of `s`.
pub fn choose_pivot_sigma(
    p: &Prepared,
    s: &LatentSettings,
) -> Result<PivotSigmaChoice, IdentifyError> {
    let knee = noise_levels(p, s)[4];
    let mut flags = [true; NG];
    flags[NG - 1] = s.gyro_bias;
    let extra = ExtraColumns::none();
    let fit_at = |sigma: f64, start: Option<&LatentStart>| {
        let settings = LatentSettings {
            pivot_sigma_nm: Some(sigma),
            marginal: true,
            ..s.clone()
        };
        ml_latent_extended(p, &settings, &extra, &flags, start, None)
    };
    // The grid, ordered from the largest σ_p to the smallest.
    let mut grid: Vec<(f64, f64, LatentFit)> = Vec::new();
    let start_of = |f: &LatentFit| LatentStart {
        q1: f.q1.clone(),
        globals: f.globals.clone(),
    };
    for j in 0..=MAX_HALVINGS {
        let sigma = knee * 0.5f64.powi(j as i32);
        let start = grid.last().map(|(_, _, f)| start_of(f));
        let fit = fit_at(sigma, start.as_ref())?;
        let nll = marginal_nll(&fit, sigma);
        grid.push((sigma, nll, fit));
        let best = argmin(&grid);
        if nll.is_finite() && best + 1 < grid.len() && nll > grid[best].1 {
            break;
        }
    }
    // Where the knee's level already beats its half, the row may be noisier than the knee's
    // torque (a model error of the pivot's own): double until the NLL rises.
    if argmin(&grid) == 0 {
        for _ in 0..MAX_DOUBLINGS {
            let sigma = 2.0 * grid[0].0;
            let fit = fit_at(sigma, Some(&start_of(&grid[0].2)))?;
            let nll = marginal_nll(&fit, sigma);
            let rose = !(nll < grid[0].1);
            grid.insert(0, (sigma, nll, fit));
            if rose {
                break;
            }
        }
    }
    let best = argmin(&grid);
    let mut trials: Vec<(f64, f64)> = grid.iter().map(|(s, v, _)| (*s, *v)).collect();
    // The parabola's vertex in ln σ (equal steps of ln 2) through the best point and its
    // neighbours, where both exist.
    let mut chosen = best;
    if best > 0 && best + 1 < grid.len() {
        let (a, b, c) = (grid[best - 1].1, grid[best].1, grid[best + 1].1);
        let curvature = a - 2.0 * b + c;
        if curvature > 0.0 {
            // Offset in halvings from the best point (towards smaller σ is positive).
            let t = (0.5 * (a - c) / curvature).clamp(-0.5, 0.5);
            let sigma = grid[best].0 * 0.5f64.powf(t);
            let start = LatentStart {
                q1: grid[best].2.q1.clone(),
                globals: grid[best].2.globals.clone(),
            };
            let fit = fit_at(sigma, Some(&start))?;
            let nll = marginal_nll(&fit, sigma);
            trials.push((sigma, nll));
            if nll < grid[best].1 {
                grid.push((sigma, nll, fit));
                chosen = grid.len() - 1;
            }
        }
    }
    let (sigma_nm, _, fit) = grid.swap_remove(chosen);
    Ok(PivotSigmaChoice {
        sigma_nm,
        knee_sigma_nm: knee,
        trials,
        fit,
    })
}

/// Index of the smallest finite NLL of `grid` (0 when none is finite).
fn argmin(grid: &[(f64, f64, LatentFit)]) -> usize {
    (0..grid.len())
        .filter(|&i| grid[i].1.is_finite())
        .min_by(|&a, &b| grid[a].1.total_cmp(&grid[b].1))
        .unwrap_or(0)
}

/// The latent-q1 ML with the pivot row's noise level chosen by the marginal likelihood
/// ([`choose_pivot_sigma`]) when `s` asks for it (`choose_pivot_sigma` and no `pivot_sigma_nm`);
/// otherwise [`ml_latent`] at the levels of `s`.
pub fn ml_latent_at_chosen_pivot(
    p: &Prepared,
    s: &LatentSettings,
) -> Result<Estimate, IdentifyError> {
    if !s.choose_pivot_sigma || s.pivot_sigma_nm.is_some() {
        return ml_latent(p, s);
    }
    let choice = choose_pivot_sigma(p, s)?;
    let mut e = choice.fit.estimate;
    e.pivot_sigma_nm = Some(choice.sigma_nm);
    Ok(e)
}
