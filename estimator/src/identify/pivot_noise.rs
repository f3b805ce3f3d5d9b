//! The pivot row's noise level, chosen by the marginal likelihood.
//!
//! The pivot has no sensor of torque: its row is the pivot's equation of motion, and its residual
//! is whatever the model and the discretization leave there (a process noise). Its level σ_p sets
//! how closely the latent q1 must follow the dynamics and how much of the accelerometer's noise it
//! may follow instead. The joint likelihood over (q1, β, σ_p) cannot choose it (the latent q1 can
//! satisfy the row exactly, and σ_p falls to zero); the marginal one can, because integrating q1
//! out charges every unit of freedom the row gives up:
//!
//! −ln p(data | β, σ_p) ≈ ½χ²(q̂1, β; σ_p) + (n_p/2)·ln σ_p² + the Laplace terms
//! (`identify::latent::laplace_terms`)
//!
//! with n_p the pivot-row samples (the normalization of their density, which the joint cost leaves
//! out as a constant at a fixed σ_p). Borrowing the knee torque's level instead overstated it on
//! the test sessions and biased the pivot inertia where the pivot hardly accelerates
//! (docs/identification-methods.md, "The pivot row's noise level").
//!
//! The search ([`choose_pivot_sigma`]): joint fits at σ_knee·4^−j, j = 0, 1, …, each warm-started
//! from the last and scored by the marginal NLL at its optimum. Steps down go on while they lower
//! it, at most [`MAX_STEPS_DOWN`]; one that lowers it by less than [`FLAT_NLL`] is kept and ends
//! the search. Where the first step down is worse, up to [`MAX_STEPS_UP`] steps up, kept while
//! they lower it. A step whose fit fails counts as worse. [`ml_latent_at_chosen_pivot`], the
//! `ml_latent` method of `leg identify`, then fits β to the marginal likelihood at the chosen level.

use super::error::IdentifyError;
use super::estimate::Estimate;
use super::latent::{
    ExtraColumns, LatentFit, LatentSettings, LatentStart, laplace_terms, ml_latent,
    ml_latent_extended, noise_levels,
};
use super::prepare::Prepared;
use crate::model::leg::N_BETA;

/// Globals of the plain latent ML: β1…β9 and the gyro bias.
const NG: usize = N_BETA + 1;

/// Step of the search in σ_p: a factor 4.
const STEP: f64 = 4.0;
/// Most steps of σ_p below the knee torque's level (down to σ_knee/16). On the test sessions two
/// more steps gained 2.8 and 0.3 in NLL and moved β1–β5 by at most 0.06 % of their values, at twice
/// and five times the first fit's iterations (the pivot row all but a hard constraint).
pub const MAX_STEPS_DOWN: usize = 2;
/// Most steps above it.
pub const MAX_STEPS_UP: usize = 2;
/// A step down that lowers the marginal NLL by less than this ends the search there: where the
/// model fits, the NLL falls towards the strong-constraint limit (the pivot row exact) as σ_p
/// shrinks and flattens out, and a likelihood ratio of e is no evidence for a smaller level.
pub const FLAT_NLL: f64 = 1.0;

/// Convergence tolerance of the search's fits [½χ²]: they are compared by an NLL difference of
/// [`FLAT_NLL`], so a tenth of it suffices (the final marginal fit converges to the caller's).
pub const SEARCH_TOLERANCE: f64 = 0.1;

/// The chosen pivot noise level and the fit there.
#[derive(Debug, Clone, PartialEq)]
pub struct PivotSigmaChoice {
    /// σ_p [N·m].
    pub sigma_nm: f64,
    /// The joint fit at σ_p.
    pub fit: LatentFit,
}

/// The marginal negative log-likelihood of `fit` at pivot noise `sigma`, its Laplace terms
/// `laplace` (up to a constant common to every σ_p on the same data).
fn marginal_nll(fit: &LatentFit, laplace: f64, sigma: f64) -> f64 {
    let pivot_samples = fit.samples as f64;
    fit.cost() + laplace + 0.5 * pivot_samples * (sigma * sigma).ln()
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
    // Joint fits at each level, scored by the marginal NLL at their optimum.
    let fit_at = |sigma: f64, start: Option<&LatentFit>| {
        let settings = LatentSettings {
            pivot_sigma_nm: Some(sigma),
            marginal: false,
            tolerance: s.tolerance.max(SEARCH_TOLERANCE),
            ..s.clone()
        };
        let start = start.map(|f| LatentStart {
            q1: f.q1.clone(),
            globals: f.globals.clone(),
        });
        let fit = ml_latent_extended(p, &settings, &extra, &flags, start.as_ref(), None)?;
        let nll = marginal_nll(&fit, laplace_terms(p, &extra, &fit)?, sigma);
        Ok::<_, IdentifyError>((nll, fit))
    };
    let (sigma_nm, fit) = search_levels(knee, fit_at)?;
    Ok(PivotSigmaChoice { sigma_nm, fit })
}

/// The search's stop rules (module doc) over any scored level: `score(σ, start)` fits at σ from
/// the fit `start` of the level before (None at `first`) and returns its marginal NLL and fit.
/// Returns the chosen level and its fit; Err only when the fit at `first` fails.
fn search_levels<T, E>(
    first: f64,
    mut score: impl FnMut(f64, Option<&T>) -> Result<(f64, T), E>,
) -> Result<(f64, T), E> {
    let (nll, fit) = score(first, None)?;
    let mut best = (first, nll, fit);
    for dir in [1.0 / STEP, STEP] {
        let steps = if dir < 1.0 {
            MAX_STEPS_DOWN
        } else {
            MAX_STEPS_UP
        };
        let mut moved = false;
        for _ in 0..steps {
            let sigma = best.0 * dir;
            // A level whose fit fails (its band not positive definite) loses, like a worse one.
            let Ok((nll, fit)) = score(sigma, Some(&best.2)) else {
                break;
            };
            let gain = best.1 - nll;
            if !(gain > 0.0) {
                break;
            }
            moved = true;
            best = (sigma, nll, fit);
            if dir < 1.0 && gain < FLAT_NLL {
                break;
            }
        }
        if moved {
            break;
        }
    }
    Ok((best.0, best.2))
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
    // The β of the marginal likelihood at the chosen level, from the joint fit there.
    let settings = LatentSettings {
        pivot_sigma_nm: Some(choice.sigma_nm),
        marginal: true,
        ..s.clone()
    };
    let mut flags = [true; NG];
    flags[NG - 1] = s.gyro_bias;
    let start = LatentStart {
        q1: choice.fit.q1,
        globals: choice.fit.globals,
    };
    let mut e = ml_latent_extended(
        p,
        &settings,
        &ExtraColumns::none(),
        &flags,
        Some(&start),
        None,
    )?
    .estimate;
    e.pivot_sigma_nm = Some(choice.sigma_nm);
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the search from σ = 1 over a table of NLL by level exponent j (σ = 4^j; None: the fit
    /// fails) and returns the chosen exponent and the exponents tried, in order.
    fn run(nll: impl Fn(i32) -> Option<f64>) -> (Result<i32, ()>, Vec<i32>) {
        let mut tried = Vec::new();
        let exponent = |sigma: f64| sigma.log(STEP).round() as i32;
        let chosen = search_levels(1.0, |sigma, start: Option<&i32>| {
            let j = exponent(sigma);
            tried.push(j);
            // Each fit after the first starts from the level before it.
            if let Some(&from) = start {
                assert_eq!((j - from).abs(), 1, "warm start from a neighbour");
            }
            nll(j).map(|v| (v, j)).ok_or(())
        })
        .map(|(sigma, j)| {
            assert_eq!(exponent(sigma), j);
            j
        });
        (chosen, tried)
    }

    #[test]
    fn a_steadily_falling_nll_stops_at_the_floor() {
        let (chosen, tried) = run(|j| Some(100.0 * j as f64));
        assert_eq!(chosen, Ok(-(MAX_STEPS_DOWN as i32)));
        assert_eq!(tried, vec![0, -1, -2]);
    }

    #[test]
    fn a_step_that_gains_less_than_flat_is_kept_and_ends_the_search() {
        let table = [(0, 50.0), (-1, 10.0), (-2, 10.0 - 0.5 * FLAT_NLL)];
        let (chosen, tried) = run(|j| table.iter().find(|e| e.0 == j).map(|e| e.1));
        assert_eq!(chosen, Ok(-2));
        let table = [(0, 50.0), (-1, 50.0 - 0.5 * FLAT_NLL), (-2, 0.0)];
        let (chosen, tried_flat) = run(|j| table.iter().find(|e| e.0 == j).map(|e| e.1));
        assert_eq!(
            chosen,
            Ok(-1),
            "the flat first step is kept and ends the search"
        );
        assert_eq!(tried_flat, vec![0, -1]);
        assert_eq!(tried, vec![0, -1, -2]);
    }

    #[test]
    fn a_worse_level_below_turns_the_search_upwards() {
        // Minimum at σ = 4 (j = 1): down loses, up gains once, then loses.
        let (chosen, tried) = run(|j| Some(((j - 1) * (j - 1)) as f64 * 10.0));
        assert_eq!(chosen, Ok(1));
        assert_eq!(tried, vec![0, -1, 1, 2]);
        // Rising everywhere but at the knee: the knee's level stays.
        let (chosen, tried) = run(|j| Some((j * j) as f64));
        assert_eq!(chosen, Ok(0));
        assert_eq!(tried, vec![0, -1, 1]);
        // Up steps are not stopped by a small gain, only by a loss or the cap.
        let (chosen, _) = run(|j| Some(if j < 0 { 10.0 } else { -0.1 * j as f64 }));
        assert_eq!(chosen, Ok(MAX_STEPS_UP as i32));
    }

    #[test]
    fn a_level_whose_fit_fails_counts_as_a_loss() {
        // The fit below the knee fails: the search goes up instead of failing.
        let (chosen, tried) = run(|j| (j >= 0).then_some(10.0 - j as f64 * 2.0));
        assert_eq!(chosen, Ok(2));
        assert_eq!(tried, vec![0, -1, 1, 2]);
        // A failure after a gain keeps the last good level.
        let (chosen, _) = run(|j| (j >= -1).then_some(100.0 * j as f64));
        assert_eq!(chosen, Ok(-1));
        // Only a failure at the first level fails the search.
        let (chosen, tried) = run(|j| (j != 0).then_some(0.0));
        assert_eq!(chosen, Err(()));
        assert_eq!(tried, vec![0]);
    }
}
