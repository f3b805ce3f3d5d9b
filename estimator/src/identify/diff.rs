//! Filtered central differences (thesis (3.83)–(3.84)) and decimation.

/// Central difference with half-width `n_cd` samples: (x[k+n] − x[k−n]) / (2 n T_s).
///
/// The first and last `n_cd` samples have no symmetric neighbours; they are filled with the nearest
/// valid value so the output has the input's length. Callers that need exact values use
/// [`valid_range`].
pub fn central_difference(x: &[f64], n_cd: usize, ts: f64) -> Vec<f64> {
    let n = x.len();
    let h = n_cd.max(1);
    if n <= 2 * h {
        return vec![0.0; n];
    }
    let mut d = vec![0.0; n];
    for k in h..n - h {
        d[k] = (x[k + h] - x[k - h]) / (2.0 * h as f64 * ts);
    }
    for k in 0..h {
        d[k] = d[h];
        d[n - 1 - k] = d[n - 1 - h];
    }
    d
}

/// Velocity and acceleration by filtered central differences: (3.83) on the (already filtered)
/// positions, (3.84) on the velocities. Exact on `valid_range(len, n_cd)`.
pub fn fcd(x_filtered: &[f64], n_cd: usize, ts: f64) -> (Vec<f64>, Vec<f64>) {
    let v = central_difference(x_filtered, n_cd, ts);
    let a = central_difference(&v, n_cd, ts);
    (v, a)
}

/// Indices where [`fcd`]'s acceleration is built from genuine samples only: `[2 n_cd, len − 2 n_cd)`.
pub fn valid_range(len: usize, n_cd: usize) -> std::ops::Range<usize> {
    let h = 2 * n_cd.max(1);
    if len <= 2 * h { 0..0 } else { h..len - h }
}

/// Keep every `factor`-th sample starting at 0 (filter first to avoid aliasing).
pub fn decimate<T: Copy>(x: &[T], factor: usize) -> Vec<T> {
    x.iter().step_by(factor.max(1)).copied().collect()
}
