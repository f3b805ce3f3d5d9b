//! The latent pivot trajectory integrated out: the Laplace terms of the marginal likelihood of the
//! globals.
//!
//! The joint fit over (q1, β) treats one latent value per sample as a parameter. The number of
//! such parameters grows with the session, and then (Neyman and Scott's problem) the joint optimum
//! of the other parameters need not approach their true values: where the pivot hardly
//! accelerates, a smaller pivot inertia lets the latent q̈1 follow more of the accelerometer's
//! noise at a lower price in the pivot row, and the joint cost falls by more than the data's
//! information about β1 can hold against (measured: β1 −9.9 % on a slow position-mode session,
//! docs/discrepancy.md "Weak excitation").
//!
//! The model behind the fit is generative: the pivot row is the pivot's equation of motion with a
//! process noise w_k = (Zβ)_pivot,k ~ N(0, σ_p²), the other rows are measurements. The density of a
//! trajectory q1 given β is then that of w times the Jacobian of the map q1 ↦ w, and the likelihood
//! of β is the integral over q1. With the Laplace approximation around the joint optimum q̂1,
//!
//! −ln p(data | β) ≈ ½χ²(q̂1, β) + ½ ln det H_qq − Σ_k ln |∂w_k/∂q1,k+1| + const,
//!
//! where H_qq is the Gauss–Newton matrix of ½χ² in q1 (the band the solver factors) and the map
//! from (q1,2 … q1,n−1) to (w_1 … w_n−2), with q1,0 and q1,1 free, is triangular with diagonal
//! ∂w_k/∂q1,k+1 = (M11,k + T_s·∂w_k/∂q̇1/2)/T_s². Both terms grow like N ln M11; their difference
//! is what the joint cost lacks: it rises as the pivot inertia falls, by as much as following the
//! noise gains (for linear Gaussian rows it is exact).
//!
//! The gradient in β needs the entries of H_qq⁻¹ within its band only: ½ ∂ ln det H/∂β_i =
//! ½ tr(H⁻¹ ∂H/∂β_i), and ∂H/∂β_i is a sum of stencil-local 3 × 3 blocks (the torque rows' q1
//! derivatives are linear in β). Those entries come from the banded Cholesky factor by Takahashi's
//! recursion, O(N). The dependence of the terms on q1 (through sin q1, q̇1) is left out of the
//! q1-gradient: the fit is the joint optimum in q1 and the marginal one in β.

use super::{DA, DV, G_ROWS, IdentifyError, Local, MarginalWork, NR, Problem, band_cholesky};
use crate::model::leg::N_BETA;

/// ∂d_j/∂β_i of the torque rows' derivatives d = ∂(Zβ)/∂(q1, q̇1, q̈1) at one sample (they are
/// linear in β): `[row][j][i]`, from the sample's local terms `s`, gravity `g` and the knee
/// velocity `qd2`.
fn d_beta(s: &Local, g: f64, qd2: f64) -> [[[f64; N_BETA]; 3]; 2] {
    let mut m = [[[0.0; N_BETA]; 3]; 2];
    // Pivot row: d0 = β4 g c1 + β5 g c12, d1 = −2β3 s2 q̇2 + β6 + β8 C', d2 = β1 + β2 + 2β3 c2.
    m[0][0][3] = g * s.c1;
    m[0][0][4] = g * s.c12;
    m[0][1][2] = -2.0 * s.s2 * qd2;
    m[0][1][5] = 1.0;
    m[0][1][7] = s.cf[1];
    m[0][2][0] = 1.0;
    m[0][2][1] = 1.0;
    m[0][2][2] = 2.0 * s.c2;
    // Knee row: d0 = β5 g c12, d1 = 2β3 s2 q̇1, d2 = β2 + β3 c2.
    m[1][0][4] = g * s.c12;
    m[1][1][2] = 2.0 * s.s2 * s.v;
    m[1][2][1] = 1.0;
    m[1][2][2] = s.c2;
    m
}

impl<const G: usize> Problem<'_, G> {
    /// The Laplace terms ½ ln det H_qq − Σ_k ln |T_s² ∂w_k/∂q1,k+1| at (q, glob) (module doc), and
    /// with `grad` their gradient in β added to it. Err when H_qq is not positive definite.
    pub(super) fn marginal_terms(
        &self,
        q: &[f64],
        glob: &[f64; G],
        wk: &mut MarginalWork,
        grad: Option<&mut [f64; G]>,
    ) -> Result<f64, IdentifyError> {
        let p = self.p;
        let n = p.len();
        let h = p.ts;
        wk.band.fill([0.0; 3]);
        let mut jacobian = 0.0;
        for k in 1..n - 1 {
            let (w, l) = self.weights_at(q, glob, k);
            let st = self.stencil_jacobian(&l, glob, k);
            for gi in 0..NR {
                for u in 0..3 {
                    let wj = w[gi] * st.jq[gi][u];
                    for v in 0..=u {
                        wk.band[k - 1 + u][u - v] += wj * st.jq[gi][v];
                    }
                }
            }
            jacobian += (st.d[0][2] + 0.5 * h * st.d[0][1]).abs().ln();
        }
        band_cholesky(&mut wk.band)?;
        let half_log_det: f64 = wk.band.iter().map(|r| r[0].ln()).sum();
        let value = half_log_det - jacobian;
        let Some(grad) = grad else {
            return Ok(value);
        };
        selected_inverse(&wk.band, &mut wk.inverse);
        let sigma = |a: usize, b: usize| {
            if a >= b {
                wk.inverse[a][a - b]
            } else {
                wk.inverse[b][b - a]
            }
        };
        for k in 1..n - 1 {
            let (w, l) = self.weights_at(q, glob, k);
            let st = self.stencil_jacobian(&l, glob, k);
            let db = d_beta(&l, p.g, p.qd2_w[k]);
            for (row, &gi) in G_ROWS.iter().enumerate() {
                if w[gi] == 0.0 {
                    continue;
                }
                // y = S_k·jq (S_k the stencil's 3 × 3 block of H⁻¹), then its projections on
                // (e, dv, da).
                let y: [f64; 3] = std::array::from_fn(|u| {
                    (0..3)
                        .map(|v| sigma(k - 1 + u, k - 1 + v) * st.jq[gi][v])
                        .sum()
                });
                let m = [
                    y[1],
                    (0..3).map(|u| DV[u] / h * y[u]).sum::<f64>(),
                    (0..3).map(|u| DA[u] / (h * h) * y[u]).sum::<f64>(),
                ];
                for i in 0..N_BETA {
                    // ∂jq/∂β_i · y = −Σ_j ∂d_j/∂β_i m_j; ½ tr(Σ ∂H/∂β_i) = Σ_g w_g ∂jq_gᵀ Σ jq_g.
                    let djy = -(0..3).map(|j| db[row][j][i] * m[j]).sum::<f64>();
                    grad[i] += w[gi] * djy;
                }
            }
            let diag = st.d[0][2] + 0.5 * h * st.d[0][1];
            for i in 0..N_BETA {
                grad[i] -= (db[0][2][i] + 0.5 * h * db[0][1][i]) / diag;
            }
        }
        Ok(value)
    }
}

/// H⁻¹ within the band of a pentadiagonal H from its Cholesky factor `l` (`l[i][d]` = L(i, i−d)),
/// by Takahashi's recursion: Σ(i, j) = (δ_ij/L_ii − Σ_{m>i} L(m, i) Σ(m, j))/L_ii for j ≥ i,
/// from the last row up. `out[i][d]` = Σ(i, i−d).
pub(super) fn selected_inverse(l: &[[f64; 3]], out: &mut [[f64; 3]]) {
    let n = l.len();
    let get = |out: &[[f64; 3]], a: usize, b: usize| {
        if a >= b { out[a][a - b] } else { out[b][b - a] }
    };
    for i in (0..n).rev() {
        let last = (i + 2).min(n - 1);
        for j in (i..=last).rev() {
            let mut s = if i == j { 1.0 / l[i][0] } else { 0.0 };
            for m in i + 1..=last {
                s -= l[m][m - i] * get(out, m, j);
            }
            out[j][j - i] = s / l[i][0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::selected_inverse;
    use crate::config::RigConfig;
    use crate::discrepancy::study::prep_for;
    use crate::identify::Dataset;
    use crate::identify::dataset::simulate_session;
    use crate::identify::latent::{
        ExtraColumns, LatentSettings, MarginalWork, NG, Prepared, Problem, band_cholesky,
        ml_latent_extended,
    };
    use crate::model::leg::N_BETA;

    #[test]
    fn the_gradient_of_the_laplace_terms_matches_their_finite_differences() {
        let rig = RigConfig::default();
        let rows = simulate_session(&rig, 2.0, 3, true).unwrap();
        let p = Prepared::new(&Dataset::from_rows(&rows, &rig).unwrap(), &prep_for(&rig)).unwrap();
        let extra = ExtraColumns::none();
        let settings = LatentSettings {
            gyro_bias: false,
            ..LatentSettings::default()
        };
        let mut flags = [true; NG];
        flags[NG - 1] = false;
        let fit = ml_latent_extended(&p, &settings, &extra, &flags, None, None).unwrap();
        let glob: [f64; NG] = std::array::from_fn(|i| fit.globals[i]);
        let mut prob = Problem::<NG>::new(&p, flags, &extra);
        prob.w = fit.weights;
        let mut wk = MarginalWork::new(p.len());
        let mut grad = [0.0; NG];
        prob.marginal_terms(&fit.q1, &glob, &mut wk, Some(&mut grad))
            .unwrap();
        for i in 0..N_BETA {
            // The terms are ~10⁴ and carry rounding of ~10⁻⁷ from the ill-conditioned band
            // (entries from 1 to 10¹⁵): the tolerance allows 10⁻⁶ of it over the step.
            let step = 1e-4 * glob[i].abs().max(1e-4);
            let at = |d: f64, wk: &mut MarginalWork| {
                let mut g = glob;
                g[i] += d;
                prob.marginal_terms(&fit.q1, &g, wk, None).unwrap()
            };
            let fd = (at(step, &mut wk) - at(-step, &mut wk)) / (2.0 * step);

            assert!(
                (fd - grad[i]).abs() <= 1e-4 * fd.abs().max(grad[i].abs()) + 1e-6 / step,
                "β{}: analytic {} finite differences {fd}",
                i + 1,
                grad[i]
            );
        }
    }

    #[test]
    fn the_selected_inverse_matches_the_dense_inverse_within_the_band() {
        let n = 9;
        let mut band = vec![[0.0; 3]; n];
        let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for d in 0..3.min(i + 1) {
                let v = if d == 0 {
                    5.0 + i as f64 * 0.3
                } else {
                    0.7 - 0.2 * d as f64 + 0.05 * i as f64
                };
                band[i][d] = v;
                dense[(i, i - d)] = v;
                dense[(i - d, i)] = v;
            }
        }
        let inv = dense.try_inverse().unwrap();
        band_cholesky(&mut band).unwrap();
        let mut out = vec![[0.0; 3]; n];
        selected_inverse(&band, &mut out);
        for i in 0..n {
            for d in 0..3.min(i + 1) {
                let (a, b) = (out[i][d], inv[(i, i - d)]);
                assert!(
                    (a - b).abs() < 1e-12 * b.abs().max(1.0),
                    "({i}, {d}): {a} vs {b}"
                );
            }
        }
    }
}
