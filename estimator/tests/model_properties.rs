//! Properties of the leg and walker models: regressor ≡ inverse dynamics, forward/inverse consistency,
//! energy conservation of the RK4 integrator without friction.

use leg_estimator::RigConfig;
use leg_estimator::integrate::{ChainState, rk4_zoh};
use leg_estimator::model::PlanarChain;
use leg_estimator::model::leg::{Leg, LegParams};
use leg_estimator::model::walker::{Walker, WalkerParams};
use nalgebra::{SVector, Vector1, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn default_params() -> LegParams {
    RigConfig::default().leg.params()
}

fn random_vec<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SVector<f64, N> {
    SVector::from_fn(|_, _| rng.random_range(-scale..scale))
}

#[test]
fn leg_regressor_times_beta_equals_inverse_dynamics() {
    let leg = Leg::new(9.81);
    let beta = default_params().beta();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..2000 {
        let q: Vector2<f64> = random_vec(&mut rng, 3.0);
        let qd: Vector2<f64> = random_vec(&mut rng, 8.0);
        let qdd: Vector2<f64> = random_vec(&mut rng, 50.0);
        let id = leg.inverse_dynamics(&beta, &q, &qd, &qdd);
        let zb = leg.regressor(&q, &qd, &qdd) * beta;
        let err = (id - zb).abs().max();
        assert!(
            err < 1e-12,
            "Zβ − ID = {err:e} at q={q:?} qd={qd:?} qdd={qdd:?}"
        );
    }
}

#[test]
fn walker_regressor_times_beta_equals_inverse_dynamics() {
    let w = Walker;
    let beta = WalkerParams::thesis().beta();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..2000 {
        let q: Vector3<f64> = random_vec(&mut rng, 3.0);
        let qd: Vector3<f64> = random_vec(&mut rng, 5.0);
        let qdd: Vector3<f64> = random_vec(&mut rng, 20.0);
        let id = w.inverse_dynamics(&beta, &q, &qd, &qdd);
        let zb = w.regressor(&q, &qd, &qdd) * beta;
        let err = (id - zb).abs().max() / id.abs().max().max(1.0);
        assert!(err < 1e-12, "walker Zβ − ID = {err:e}");
    }
}

#[test]
fn forward_then_inverse_dynamics_returns_the_input() {
    let leg = Leg::new(9.81);
    let beta = default_params().beta();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..500 {
        let q: Vector2<f64> = random_vec(&mut rng, 3.0);
        let qd: Vector2<f64> = random_vec(&mut rng, 8.0);
        let u = Vector1::new(rng.random_range(-3.0..3.0));
        let qdd = leg
            .forward_dynamics(&beta, &q, &qd, &u)
            .expect("D is positive definite");
        let tau = leg.inverse_dynamics(&beta, &q, &qd, &qdd);
        assert!(
            tau[0].abs() < 1e-12,
            "pivot torque must vanish, got {}",
            tau[0]
        );
        assert!((tau[1] - u[0]).abs() < 1e-12);
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential() {
    let leg = Leg::new(9.81);
    let beta = default_params().beta();
    let w = Walker;
    let wb = WalkerParams::thesis().beta();
    let h = 1e-6;
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for _ in 0..200 {
        let q: Vector2<f64> = random_vec(&mut rng, 3.0);
        let g = leg.gravity(&beta, &q);
        for i in 0..2 {
            let mut e = Vector2::zeros();
            e[i] = h;
            let num = (leg.potential_energy(&beta, &(q + e))
                - leg.potential_energy(&beta, &(q - e)))
                / (2.0 * h);
            assert!(
                (num - g[i]).abs() < 1e-7,
                "leg ∂V/∂q{i} = {num} vs G = {}",
                g[i]
            );
        }
        let q3: Vector3<f64> = random_vec(&mut rng, 3.0);
        let g3 = w.gravity(&wb, &q3);
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = h;
            let num = (w.potential_energy(&wb, &(q3 + e)) - w.potential_energy(&wb, &(q3 - e)))
                / (2.0 * h);
            assert!(
                (num - g3[i]).abs() < 1e-6 * g3[i].abs().max(1.0),
                "walker ∂V/∂q{i}"
            );
        }
    }
}

fn energy_drift<const N: usize, const P: usize, const U: usize>(
    chain: &impl PlanarChain<N, P, U>,
    beta: &SVector<f64, P>,
    x0: ChainState<N>,
    seconds: f64,
    substeps: u32,
) -> f64 {
    let energy = |x: &ChainState<N>| {
        chain.kinetic_energy(beta, &x.q, &x.qd) + chain.potential_energy(beta, &x.q)
    };
    let e0 = energy(&x0);
    let dt = 1e-3;
    let mut x = x0;
    let mut scale = e0.abs();
    let mut worst: f64 = 0.0;
    let u = SVector::<f64, U>::zeros();
    for _ in 0..(seconds / dt).round() as usize {
        x = rk4_zoh(&x, dt, substeps, |q, qd| {
            chain
                .forward_dynamics(beta, q, qd, &u)
                .expect("positive definite D")
        });
        let e = energy(&x);
        scale = scale.max(chain.kinetic_energy(beta, &x.q, &x.qd));
        worst = worst.max((e - e0).abs());
    }
    worst / scale
}

#[test]
fn rk4_conserves_energy_without_friction() {
    let leg = Leg::new(9.81);
    let mut p = default_params();
    (
        p.viscous_pivot,
        p.viscous_knee,
        p.coulomb_pivot,
        p.coulomb_knee,
    ) = (0.0, 0.0, 0.0, 0.0);
    let beta = p.beta();
    // A large, chaotic swing with the bench's integrator settings (1 kHz, 10 RK4 sub-steps).
    let x0 = ChainState {
        q: Vector2::new(1.2, -0.9),
        qd: Vector2::new(0.5, 2.0),
    };
    let substeps = RigConfig::default().simulation.substeps;
    let drift = energy_drift(&leg, &beta, x0, 10.0, substeps);
    assert!(
        drift < 1e-8,
        "relative energy drift {drift:e} over 10 s at 1 kHz, {substeps} sub-steps"
    );
    // A bench-sized swing with plain 1 kHz RK4 steps (no sub-steps).
    let x0 = ChainState {
        q: Vector2::new(0.3, 1.0),
        qd: Vector2::new(0.0, 0.0),
    };
    let drift = energy_drift(&leg, &beta, x0, 10.0, 1);
    assert!(
        drift < 1e-8,
        "relative energy drift {drift:e} over 10 s at 1 kHz, no sub-steps"
    );
}

#[test]
fn rk4_conserves_walker_energy() {
    let w = Walker;
    let beta = WalkerParams::thesis().beta();
    // Torso-up configuration close to upright, released from rest, over the thesis's 0.68 s experiment.
    let x0 = ChainState {
        q: Vector3::new(0.15, 2.8, 0.3),
        qd: Vector3::new(-0.4, 0.5, 0.2),
    };
    let drift = energy_drift(&w, &beta, x0, 0.68, 1);
    assert!(drift < 1e-8, "relative energy drift {drift:e}");
}

#[test]
fn urdf_names_both_joints_and_masses() {
    let p = default_params();
    let u = leg_estimator::model::urdf::leg_urdf(&p, "leg");
    assert!(u.contains("<joint name=\"pivot\"") && u.contains("<joint name=\"knee\""));
    assert!(u.contains(&format!("<mass value=\"{:e}\"/>", p.m1)));
    assert!(u.contains(&format!("xyz=\"0 0 {:e}\"", -p.l1)));
}
