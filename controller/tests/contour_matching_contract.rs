//! Contour matching finds the minimum-sum pairing exactly and does not depend on the order of
//! the samples it reorders; the near contour reaches the desired contour when `d <= μ(d)` and
//! stops exactly at `μ(d)` otherwise.

// Matched samples are copies of input samples: exact comparison is the contract.
#![allow(clippy::float_cmp)]

mod common;

use rand::Rng;
use rand::seq::SliceRandom;
use sandservo_controller::ControllerError;
use sandservo_controller::params::ContourMatching;
use sandservo_controller::vision::{
    Contour, assignment, joint_height_px, match_contours, matched_distance_px,
    mean_pair_distance_px, near_contour, pair_contours,
};

fn random_contour(rng: &mut impl Rng, n: usize, spread_px: f64) -> Contour {
    let mut c = Contour::new(
        (0..n)
            .map(|_| {
                [
                    300.0 + rng.random_range(-spread_px..spread_px),
                    rng.random_range(100.0..200.0),
                ]
            })
            .collect(),
    );
    c.sort_by_v();
    c
}

fn shuffled(c: &Contour, rng: &mut impl Rng) -> Contour {
    let mut pts = c.points_px.clone();
    pts.shuffle(rng);
    Contour::new(pts)
}

fn brute_force_sum(a: &Contour, b: &Contour) -> f64 {
    fn rec(a: &Contour, b: &Contour, i: usize, used: &mut [bool]) -> f64 {
        if i == a.len() {
            return 0.0;
        }
        let mut best = f64::INFINITY;
        for j in 0..b.len() {
            if !used[j] {
                used[j] = true;
                let p = a.points_px[i];
                let q = b.points_px[j];
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                best = best.min(d + rec(a, b, i + 1, used));
                used[j] = false;
            }
        }
        best
    }
    rec(a, b, 0, &mut vec![false; b.len()])
}

#[test]
fn matching_is_the_exact_minimum_sum() {
    let mut rng = common::rng(1);
    for _ in 0..30 {
        let a = random_contour(&mut rng, 7, 40.0);
        let b = random_contour(&mut rng, 7, 40.0);
        let m = match_contours(&a, &b).expect("same N");
        let sum = mean_pair_distance_px(&a, &m).expect("same N") * 7.0;
        assert!((sum - brute_force_sum(&a, &b)).abs() < 1e-9);
    }
}

#[test]
fn matching_does_not_depend_on_the_order_of_samples() {
    let mut rng = common::rng(2);
    for _ in 0..50 {
        let a = random_contour(&mut rng, 10, 60.0);
        let b = random_contour(&mut rng, 10, 60.0);
        let reference = match_contours(&a, &b).expect("same N");
        for _ in 0..5 {
            let b2 = shuffled(&b, &mut rng);
            assert_eq!(match_contours(&a, &b2).expect("same N"), reference);
            assert!(
                (matched_distance_px(&a, &b2).expect("same N")
                    - matched_distance_px(&a, &b).expect("same N"))
                .abs()
                    < 1e-12
            );
            assert_eq!(
                pair_contours(&a, &b2, ContourMatching::ByV).expect("same N"),
                pair_contours(&a, &b, ContourMatching::ByV).expect("same N")
            );
        }
        // Matching never does worse than pairing by index.
        assert!(
            matched_distance_px(&a, &b).expect("same N")
                <= mean_pair_distance_px(&a, &b).expect("same N") + 1e-12
        );
        // A contour matched to a shuffled copy of itself is itself, at distance 0.
        let a2 = shuffled(&a, &mut rng);
        assert_eq!(match_contours(&a, &a2).expect("same N"), a);
        assert_eq!(matched_distance_px(&a, &a2).expect("same N"), 0.0);
    }
}

#[test]
fn near_contour_reaches_the_desired_one_when_close() {
    let mut rng = common::rng(3);
    let current = random_contour(&mut rng, 10, 5.0);
    // Desired: the current contour pushed 30 px to the left, samples shuffled.
    let desired = shuffled(
        &Contour::new(
            current
                .points_px
                .iter()
                .map(|p| [p[0] - 30.0, p[1]])
                .collect(),
        ),
        &mut rng,
    );
    for matching in [ContourMatching::Assignment, ContourMatching::ByV] {
        let near = near_contour(&current, &desired, 42.0, matching).expect("same N");
        assert!(!near.scaled);
        assert_eq!(near.near_px, near.desired_matched_px);
        assert!(near.distance_px <= 30.0 + 1e-9);
        // Every desired sample is reached.
        let mut got = near.near_px.points_px.clone();
        let mut want = desired.points_px.clone();
        got.sort_by(|a, b| a[1].total_cmp(&b[1]));
        want.sort_by(|a, b| a[1].total_cmp(&b[1]));
        assert_eq!(got, want);
    }
}

#[test]
fn near_contour_stops_at_the_mean_human_push_when_far() {
    let mut rng = common::rng(4);
    let current = random_contour(&mut rng, 10, 5.0);
    let desired = Contour::new(
        current
            .points_px
            .iter()
            .map(|p| [p[0] - 120.0, p[1] + 10.0])
            .collect(),
    );
    let near = near_contour(&current, &desired, 42.0, ContourMatching::Assignment).expect("N");
    assert!(near.scaled && near.distance_px > 42.0);
    let d = mean_pair_distance_px(&current, &near.near_px).expect("same N");
    assert!((d - 42.0).abs() < 1e-9, "d(x_k, x*) = {d}");
    // Each near sample lies on the segment from its current sample to its matched desired one.
    let s = 42.0 / near.distance_px;
    for ((k, t), n) in current
        .points_px
        .iter()
        .zip(&near.desired_matched_px.points_px)
        .zip(&near.near_px.points_px)
    {
        for c in 0..2 {
            assert!((n[c] - (k[c] + s * (t[c] - k[c]))).abs() < 1e-9);
        }
    }
}

#[test]
fn joint_height_is_the_v_extent_of_both() {
    let a = Contour::new(vec![[0.0, 10.0], [5.0, 40.0]]);
    let b = Contour::new(vec![[3.0, 25.0], [1.0, 110.0]]);
    assert_eq!(joint_height_px(&a, &b).expect("non-empty"), 100.0);
}

#[test]
fn bad_contours_are_errors() {
    let a = Contour::new(vec![[0.0, 0.0]; 10]);
    let b = Contour::new(vec![[0.0, 0.0]; 9]);
    assert!(matches!(
        match_contours(&a, &b),
        Err(ControllerError::ContourLengthMismatch {
            current: 10,
            desired: 9
        })
    ));
    assert!(matches!(
        match_contours(&Contour::default(), &Contour::default()),
        Err(ControllerError::BadContour { .. })
    ));
    let nan = Contour::new(vec![[f64::NAN, 0.0]; 10]);
    assert!(matches!(
        near_contour(&a, &nan, 42.0, ContourMatching::Assignment),
        Err(ControllerError::BadContour { .. })
    ));
    assert!(matches!(
        near_contour(&a, &a, 0.0, ContourMatching::Assignment),
        Err(ControllerError::InvalidParam { .. })
    ));
    assert!(assignment(&[1.0, 2.0, 3.0], 2).is_err());
}

#[test]
fn nearest_pairing_takes_each_samples_nearest_sample() {
    let mut rng = common::rng(5);
    for _ in 0..50 {
        let a = random_contour(&mut rng, 10, 30.0);
        let b = shuffled(&random_contour(&mut rng, 10, 30.0), &mut rng);
        let paired = pair_contours(&a, &b, ContourMatching::Nearest).expect("same N");
        for (p, q) in a.points_px.iter().zip(&paired.points_px) {
            assert!(
                b.points_px.contains(q),
                "{q:?} is not a sample of the other"
            );
            let d = |x: &[f64; 2]| ((p[0] - x[0]).powi(2) + (p[1] - x[1]).powi(2)).sqrt();
            assert!(
                b.points_px.iter().all(|o| d(q) <= d(o)),
                "{q:?} not nearest"
            );
        }
        // No permutation pairs closer on the mean.
        let nearest = mean_pair_distance_px(&a, &paired).expect("same N");
        assert!(nearest <= matched_distance_px(&a, &b).expect("same N") + 1e-9);
    }
    // Two contours that are one shifted: every sample's nearest is its shifted self.
    let a = Contour::new(
        (0..10)
            .map(|i| [400.0, 100.0 + 20.0 * f64::from(i)])
            .collect(),
    );
    let b = Contour::new(
        a.points_px
            .iter()
            .rev()
            .map(|p| [p[0] - 5.0, p[1]])
            .collect(),
    );
    let paired = pair_contours(&a, &b, ContourMatching::Nearest).expect("same N");
    assert!(
        a.points_px
            .iter()
            .zip(&paired.points_px)
            .all(|(p, q)| q == &[p[0] - 5.0, p[1]])
    );
}
