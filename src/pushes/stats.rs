//! The numbers read off scored cases: summaries, a paired comparison with a bootstrap
//! interval, and leave-one-user-out cross-validation of a calibration grid.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use super::metric::{Summary, summary};

/// Bootstrap resamples of a paired comparison.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// One method against another on the same cases.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Paired {
    /// Cases compared.
    pub n: usize,
    /// Cases where the first method's error is lower.
    pub better: usize,
    /// Mean of (first - second), px.
    pub mean_difference_px: f64,
    /// 95 % bootstrap interval of that mean (percentile, [`BOOTSTRAP_RESAMPLES`] resamples
    /// of the cases, seed 0), px.
    pub interval_px: [f64; 2],
}

/// `a` against `b`, case by case (equal lengths; `None` when empty or unequal).
pub fn paired(a: &[f64], b: &[f64]) -> Option<Paired> {
    if a.is_empty() || a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| (0..n).map(|_| d[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |p: f64| means[((p * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    Some(Paired {
        n,
        better: d.iter().filter(|x| **x < 0.0).count(),
        mean_difference_px: mean,
        interval_px: [at(0.025), at(0.975)],
    })
}

/// One fold of a cross-validation: the value chosen on the other users and its error on the
/// held-out one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fold {
    /// The held-out user.
    pub user: u32,
    /// The grid point with the lowest mean error over the other users' cases.
    pub chosen: usize,
    /// That mean (training error), px.
    pub train_mean_px: f64,
    /// Its mean error over the held-out user's cases, px.
    pub held_out_mean_px: f64,
    /// The held-out user's cases.
    pub held_out_cases: usize,
}

/// Leave-one-user-out cross-validation of a grid: `errors[g][c]` is grid point `g`'s error on
/// case `c` (`None`: not scored), `users[c]` case `c`'s user. For each user, the grid point
/// with the lowest mean error on the others' cases is chosen and scored on the user's.
/// Returns the folds and the held-out errors case by case (each case scored by the point
/// chosen without it).
pub fn leave_one_user_out(
    errors: &[Vec<Option<f64>>],
    users: &[u32],
) -> (Vec<Fold>, Vec<Option<f64>>) {
    let mut distinct: Vec<u32> = users.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let mut held = vec![None; users.len()];
    let mut folds = Vec::new();
    let mean_over = |g: &[Option<f64>], keep: &dyn Fn(usize) -> bool| {
        let v: Vec<f64> = g
            .iter()
            .enumerate()
            .filter(|(c, _)| keep(*c))
            .filter_map(|(_, e)| *e)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    for &user in &distinct {
        let train = |c: usize| users[c] != user;
        let test = |c: usize| users[c] == user;
        let best = errors
            .iter()
            .enumerate()
            .filter_map(|(g, e)| mean_over(e, &train).map(|m| (g, m)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((chosen, train_mean_px)) = best else {
            continue;
        };
        let Some(held_out_mean_px) = mean_over(&errors[chosen], &test) else {
            continue;
        };
        for (c, slot) in held.iter_mut().enumerate() {
            if test(c) {
                *slot = errors[chosen][c];
            }
        }
        folds.push(Fold {
            user,
            chosen,
            train_mean_px,
            held_out_mean_px,
            held_out_cases: (0..users.len()).filter(|c| test(*c)).count(),
        });
    }
    (folds, held)
}
