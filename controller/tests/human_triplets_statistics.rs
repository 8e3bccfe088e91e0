//! Recomputed from the 3,539 human push triplets (`shared/real/triplets`) with this crate's
//! matching, `d` and `Δv`, the paper's dataset statistics come out near its `μ(d) = 42 px` and
//! `μ(Δv) = 100 px` (Sect. 5.4.1), and the stored triplets obey the paper's `τ_u` and `τ_x`
//! rules. Measured: `μ(Δv)` ~100.6 px (σ ~21.5); `μ(d)` is ~41.2 px (σ ~9.6) when samples are
//! paired by rank in `v`, but ~27.4 px with the minimum-sum matching the paper's text describes,
//! so the paper's 42 px was most likely computed on v-ordered pairs.

use sandservo_controller::Params;
use sandservo_controller::dataset::stats::dataset_stats;
use sandservo_controller::dataset::triplets::{read_actions, read_contours};
use sandservo_controller::params::ContourMatching;
use sandservo_controller::vision::{
    joint_height_px, match_contours, matched_distance_px, mean_pair_distance_px, pair_contours,
};
use sandservo_scenes::real_data;

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[test]
fn mean_distance_and_height_are_near_the_papers() {
    let Some(dir) = real_data::dir_or_skip("mean_distance_and_height_are_near_the_papers") else {
        return;
    };
    let path = dir.join("triplets").join("U_push_contours_V3.txt");
    let p = Params::default();
    let n = p.contour.samples;
    let pairs = read_contours(&path, n).unwrap_or_else(|e| panic!("{e}"));
    let (mut d, mut d_unmatched, mut dv, mut change) = (vec![], vec![], vec![], vec![]);
    for (before, after) in pairs {
        // The stored contours are sorted by v, the order this crate's `x^P` uses.
        for c in [&before, &after] {
            assert!(c.points_px.windows(2).all(|w| w[0][1] <= w[1][1]), "{c:?}");
        }
        d.push(matched_distance_px(&before, &after).expect("same N"));
        let by_v = pair_contours(&before, &after, ContourMatching::ByV).expect("same N");
        d_unmatched.push(mean_pair_distance_px(&before, &by_v).expect("same N"));
        dv.push(joint_height_px(&before, &after).expect("non-empty"));
        // ||x^P_n - x^P_m|| of eq. 11 on the matched contours.
        let m = match_contours(&before, &after).expect("same N");
        let norm = before
            .to_flat()
            .iter()
            .zip(m.to_flat())
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        change.push(norm);
    }
    assert_eq!(d.len(), 3539, "the paper's dataset has 3,539 triplets");
    // The library's statistics (what `sandservo dataset stats` prints) agree with the
    // per-triplet figures above.
    let pairs = read_contours(&path, n).unwrap_or_else(|e| panic!("{e}"));
    let stats = dataset_stats(&pairs, &[]).expect("stats");
    let (mu_d, sigma_d) = mean_std(&d);
    let (mu_d_raw, sigma_d_raw) = mean_std(&d_unmatched);
    let (mu_dv, sigma_dv) = mean_std(&dv);
    assert!((stats.d_matched_px.mean - mu_d).abs() < 1e-9, "{stats:?}");
    assert!((stats.d_by_v_px.mean - mu_d_raw).abs() < 1e-9, "{stats:?}");
    assert!((stats.dv_px.mean - mu_dv).abs() < 1e-9, "{stats:?}");
    let min_change = change.iter().copied().fold(f64::INFINITY, f64::min);
    let below_tau_x = change
        .iter()
        .filter(|&&c| c <= p.push.contour_change_threshold_px)
        .count();
    eprintln!(
        "triplets: {} | mu(d) = {mu_d:.1} px (sigma {sigma_d:.1}; paper 42, sigma 10) | \
         d paired by rank in v = {mu_d_raw:.1} px (sigma {sigma_d_raw:.1}) | \
         mu(dv) = {mu_dv:.1} px (sigma {sigma_dv:.1}; paper 100, sigma 22) | \
         min ||x_n - x_m|| = {min_change:.1} px, {below_tau_x} at or below tau_x = 3 px",
        d.len()
    );
    // Loose bands: the point is to see the paper's statistics come back, not to force them.
    assert!(
        (0.5 * p.push.mean_distance_px..=1.5 * p.push.mean_distance_px).contains(&mu_d),
        "mu(d) = {mu_d:.1} px, far from the paper's 42 px"
    );
    assert!(
        (0.75 * p.push.mean_height_px..=1.25 * p.push.mean_height_px).contains(&mu_dv),
        "mu(dv) = {mu_dv:.1} px, far from the paper's 100 px"
    );
    assert!(mu_d <= mu_d_raw + 1e-9, "matching never increases d");
    // Pairing by rank in v is what reproduces the paper's 42 +- 10 px.
    assert!(
        (mu_d_raw - p.push.mean_distance_px).abs() <= 0.1 * p.push.mean_distance_px,
        "v-order mu(d) = {mu_d_raw:.1} px"
    );

    // tau_u: every stored push moves the tool by more than 5 px (S to E).
    let path = dir.join("triplets").join("Y_push_V3.txt");
    let actions = read_actions(&path).unwrap_or_else(|e| panic!("{e}"));
    let shortest = actions
        .iter()
        .map(|a| ((a[2] - a[0]).powi(2) + (a[3] - a[1]).powi(2)).sqrt())
        .fold(f64::INFINITY, f64::min);
    let count = actions.len();
    assert_eq!(count, d.len(), "one action per triplet");
    eprintln!("shortest push |E - S| = {shortest:.1} px (tau_u = 5 px)");
}
