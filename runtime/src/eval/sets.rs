//! Set metrics on feature vectors (rows of `dims` values): features normalised by the
//! reference set's mean and standard deviation (+1e-10; dimensions constant in the reference
//! only centred), then
//!
//! - FID: |μ₁ − μ₂|² + tr Σ₁ + tr Σ₂ − 2 tr (Σ₁Σ₂)^½ (Σ the unbiased covariances), with
//!   tr (Σ₁Σ₂)^½ = Σ √λ of the symmetric Σ₁^½ Σ₂ Σ₁^½ (nalgebra's symmetric eigen-decomposition;
//!   negative round-off eigenvalues count as 0);
//! - Diversity: the mean Euclidean distance over all pairs of a set;
//! - Multimodality: per condition, the mean distance over pairs of its samples, averaged over
//!   conditions.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// Mean and standard deviation (population) per dimension of `rows`.
pub fn moments(rows: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let (n, d) = (rows.len() as f64, rows.first().map_or(0, Vec::len));
    let mean: Vec<f64> = (0..d).map(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n).collect();
    let std = (0..d).map(|k| (rows.iter().map(|r| (r[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt()).collect();
    (mean, std)
}

/// A reference deviation below this counts as constant: that dimension is centred but not
/// scaled (Bailando's `(x − μ)/(σ + 1e-10)` would blow a geometric relation that never holds
/// in the reference up by 1e10 and swamp every other feature).
pub const CONSTANT_STD: f64 = 1e-6;

/// `rows` normalised by `(mean, std)` of the reference.
pub fn normalise(rows: &[Vec<f64>], by: &(Vec<f64>, Vec<f64>)) -> Vec<Vec<f64>> {
    let scale: Vec<f64> = by.1.iter().map(|&s| if s < CONSTANT_STD { 1.0 } else { s + 1e-10 }).collect();
    rows.iter().map(|r| r.iter().enumerate().map(|(k, v)| (v - by.0[k]) / scale[k]).collect()).collect()
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    let d = rows.first().map_or(0, Vec::len);
    DMatrix::from_fn(rows.len(), d, |i, k| rows[i][k])
}

fn mean_cov(rows: &[Vec<f64>]) -> (DVector<f64>, DMatrix<f64>) {
    let x = matrix(rows);
    let n = x.nrows() as f64;
    let mu = DVector::from_iterator(x.ncols(), x.column_iter().map(|c| c.sum() / n));
    let mut centred = x.clone();
    for mut row in centred.row_iter_mut() {
        row -= mu.transpose();
    }
    let cov = centred.transpose() * &centred / (n - 1.0);
    (mu, cov)
}

fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let e = SymmetricEigen::new(m.clone());
    let root = e.eigenvalues.map(|l| l.max(0.0).sqrt());
    &e.eigenvectors * DMatrix::from_diagonal(&root) * e.eigenvectors.transpose()
}

/// The Fréchet distance between the Gaussians of sets `a` and `b` (each ≥ 2 rows).
pub fn fid(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let (m1, s1) = mean_cov(a);
    let (m2, s2) = mean_cov(b);
    let r = sqrt_psd(&s1);
    let inner = &r * &s2 * &r;
    let inner = (&inner + inner.transpose()) * 0.5;
    let tr_sqrt: f64 = SymmetricEigen::new(inner).eigenvalues.iter().map(|l| l.max(0.0).sqrt()).sum();
    (m1 - m2).norm_squared() + s1.trace() + s2.trace() - 2.0 * tr_sqrt
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// The mean distance over all pairs of `rows` (0 for fewer than 2).
pub fn diversity(rows: &[Vec<f64>]) -> f64 {
    let n = rows.len();
    if n < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += distance(&rows[i], &rows[j]);
        }
    }
    sum / (n * (n - 1) / 2) as f64
}

/// The mean over `groups` (each the samples of one condition, ≥ 2) of their diversity.
pub fn multimodality(groups: &[Vec<Vec<f64>>]) -> f64 {
    let used: Vec<f64> = groups.iter().filter(|g| g.len() >= 2).map(|g| diversity(g)).collect();
    used.iter().sum::<f64>() / used.len().max(1) as f64
}
