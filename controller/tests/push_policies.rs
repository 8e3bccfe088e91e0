//! On synthetic contours, the maximum strategy pushes between the farthest matched pair (ties
//! broken by the seed, reproducibly), the average strategy between the centroids, orientations
//! follow the push or the contour normals, and `learned` without a model is a clear error.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

use sandservo_controller::error::ControllerError;
use sandservo_controller::params::PolicyParams;
use sandservo_controller::policy::{
    Action, Orientation, PushModel, PushPolicy, centroid_push, contour_normal, direction_rad,
    farthest_pair,
};
use sandservo_controller::seeded_rng;
use sandservo_controller::vision::{Contour, NearContour, PushFeatures, Roi};
use sandservo_scenes::PushStrategy;

/// A straight contour at `u = 300` over rows 100, 110, ..., 190 and a near contour pushed in
/// by `depth[i]` px at sample `i`.
fn contours(depth: [f64; 10]) -> (Contour, Contour) {
    let current: Vec<[f64; 2]> = (0..10).map(|i| [300.0, 100.0 + 10.0 * i as f64]).collect();
    let near = current
        .iter()
        .zip(depth)
        .map(|(p, d)| [p[0] - d, p[1]])
        .collect();
    (Contour::new(current), Contour::new(near))
}

fn features(current: &Contour, near: &Contour) -> PushFeatures {
    PushFeatures {
        roi: Roi::new(200, 90, 120, 110),
        clipped_roi: Roi::new(200, 90, 120, 110),
        current: current.clone(),
        near: NearContour {
            desired_matched_px: near.clone(),
            near_px: near.clone(),
            distance_px: 0.0,
            scaled: false,
        },
    }
}

#[test]
fn maximum_picks_the_farthest_pair() {
    let (c, n) = contours([0.0, 5.0, 12.0, 30.0, 18.0, 2.0, 0.0, 0.0, 1.0, 0.0]);
    let f = farthest_pair(&c, &n, 0.0, &mut seeded_rng(1)).expect("paired");
    assert_eq!(f.index, 3);
    assert_eq!(f.ties, 1);
    assert_eq!(f.start_px, [300.0, 130.0]);
    assert_eq!(f.end_px, [270.0, 130.0]);
    assert!((f.distance_px - 30.0).abs() < 1e-12);
}

#[test]
fn maximum_ties_are_broken_by_the_seed() {
    let (c, n) = contours([20.0, 0.0, 20.0, 0.0, 20.0, 0.0, 0.0, 20.0, 0.0, 0.0]);
    let tied = [0usize, 2, 4, 7];
    let picks: Vec<usize> = (0..40)
        .map(|seed| {
            farthest_pair(&c, &n, 0.0, &mut seeded_rng(seed))
                .expect("paired")
                .index
        })
        .collect();
    assert!(picks.iter().all(|i| tied.contains(i)));
    // Every tied pair is reachable, and the same seed gives the same pick.
    for t in tied {
        assert!(picks.contains(&t), "pair {t} never chosen");
    }
    for seed in 0..40u64 {
        let again = farthest_pair(&c, &n, 0.0, &mut seeded_rng(seed)).expect("paired");
        assert_eq!(again.index, picks[seed as usize]);
        assert_eq!(again.ties, 4);
    }
    // A tolerance turns near-ties into ties.
    let (c, n) = contours([20.0, 19.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        farthest_pair(&c, &n, 0.0, &mut seeded_rng(0))
            .expect("ok")
            .ties,
        1
    );
    assert_eq!(
        farthest_pair(&c, &n, 0.6, &mut seeded_rng(0))
            .expect("ok")
            .ties,
        2
    );
}

#[test]
fn average_pushes_between_centroids() {
    let (c, n) = contours([10.0, 10.0, 10.0, 10.0, 10.0, 30.0, 30.0, 30.0, 30.0, 30.0]);
    let (s, e) = centroid_push(&c, &n).expect("paired");
    assert!((s[0] - 300.0).abs() < 1e-12 && (s[1] - 145.0).abs() < 1e-12);
    assert!((e[0] - 280.0).abs() < 1e-12 && (e[1] - 145.0).abs() < 1e-12);
}

#[test]
fn mismatched_or_bad_contours_are_errors() {
    let (c, _) = contours([0.0; 10]);
    let short = Contour::new(vec![[1.0, 2.0]]);
    assert!(matches!(
        farthest_pair(&c, &short, 0.0, &mut seeded_rng(0)),
        Err(ControllerError::ContourLengthMismatch { .. })
    ));
    let nan = Contour::new(vec![[f64::NAN, 0.0]; 10]);
    assert!(matches!(
        centroid_push(&c, &nan),
        Err(ControllerError::BadContour { .. })
    ));
}

#[test]
fn orientation_follows_the_push_or_the_normals() {
    let (c, n) = contours([0.0, 0.0, 0.0, 25.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let along = PolicyParams {
        orientation: Orientation::AlongPush,
        ..PolicyParams::default()
    };
    let choice = PushPolicy::new(along)
        .strategy_push(PushStrategy::Max, features(&c, &n), 1, &mut seeded_rng(0))
        .expect("push");
    let Action::Push {
        start_px,
        end_px,
        theta_rad: Some((a, b)),
    } = choice.action
    else {
        panic!("an oriented push");
    };
    let want = direction_rad(start_px, end_px);
    assert!((a - want).abs() < 1e-12 && (b - want).abs() < 1e-12);
    // Towards -u: atan2(-25, 0) = -pi/2.
    assert!((want + std::f64::consts::FRAC_PI_2).abs() < 1e-12);

    // The straight current contour's normal, oriented along the push, points to -u as well.
    let normal = contour_normal(&c, 3, [-1.0, 0.0]).expect("tangent");
    assert!((normal[0] + 1.0).abs() < 1e-12 && normal[1].abs() < 1e-12);
    let normals = PolicyParams {
        orientation: Orientation::ContourNormals,
        ..PolicyParams::default()
    };
    let choice = PushPolicy::new(normals)
        .strategy_push(
            PushStrategy::Average,
            features(&c, &n),
            1,
            &mut seeded_rng(0),
        )
        .expect("push");
    let Action::Push {
        theta_rad: Some((a, _)),
        ..
    } = choice.action
    else {
        panic!("an oriented push");
    };
    assert!(
        (a + std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "theta_k = {a}"
    );
}

struct FixedModel;

impl PushModel for FixedModel {
    fn predict(
        &self,
        current: &[[f64; 2]],
        near: &[[f64; 2]],
    ) -> sandservo_controller::error::Result<[f64; 4]> {
        assert_eq!(current.len(), near.len());
        Ok([current[0][0], current[0][1], near[0][0], near[0][1]])
    }
}

#[test]
fn learned_needs_a_model() {
    let (c, n) = contours([5.0; 10]);
    let policy = PushPolicy::new(PolicyParams::default());
    let err = policy
        .strategy_push(
            PushStrategy::Learned,
            features(&c, &n),
            1,
            &mut seeded_rng(0),
        )
        .expect_err("no model");
    assert!(matches!(err, ControllerError::NoPushModel));
    assert!(err.to_string().contains("learned"));
    let with = PushPolicy::new(PolicyParams::default()).with_model(Box::new(FixedModel));
    assert!(with.has_model());
    let choice = with
        .strategy_push(
            PushStrategy::Learned,
            features(&c, &n),
            1,
            &mut seeded_rng(0),
        )
        .expect("model push");
    assert_eq!(
        choice.action,
        Action::Push {
            start_px: [300.0, 100.0],
            end_px: [295.0, 100.0],
            theta_rad: None
        }
    );
}
