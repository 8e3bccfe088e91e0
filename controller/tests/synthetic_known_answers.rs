//! On drawn images with known answers, the vision pipeline returns exactly them: the contour of
//! a straight edge and of a disk, the ROI of a pushed notch, the tap cell that was changed and
//! the cells a run's taps are done with, the tool and why it is missing, and seeded random
//! choices that repeat.

// Contour samples are pixel coordinates: exact comparison is the contract.
#![allow(clippy::float_cmp)]

mod common;

use common::*;
use sandservo_controller::Params;
use sandservo_controller::params::Retap;
use sandservo_controller::policy::{TapMemory, TapOutcome, decide_tap};
use sandservo_controller::vision::{Roi, ToolDetection, ToolNotVisible, Vision, Workspace};

fn vision() -> Vision {
    Vision::new(Params::default(), Workspace::whole_image()).expect("defaults")
}

#[test]
fn straight_edge_gives_its_exact_samples() {
    let v = vision();
    let f = v.frame(&sand_left(300)).expect("frame");
    let c = v.push_feature(&f, Roi::whole(W, H)).expect("contour");
    // The edge is column 299; rows 0 and 479 lie on the image border and are dropped, so the
    // boundary runs from v = 1 to v = 478 (length 477) and sample i sits at v = 1 + 477 i / 9.
    let want: Vec<[f64; 2]> = (0..10)
        .map(|i| [299.0, 1.0 + (477.0 * f64::from(i) / 9.0).round()])
        .collect();
    assert_eq!(c.points_px, want);
}

#[test]
fn contour_inside_a_roi_drops_the_roi_border() {
    let v = vision();
    let f = v.frame(&sand_left(300)).expect("frame");
    let c = v
        .push_feature(&f, Roi::new(250, 100, 100, 100))
        .expect("contour");
    let want: Vec<[f64; 2]> = (0..10)
        .map(|i| [299.0, 101.0 + (97.0 * f64::from(i) / 9.0).round()])
        .collect();
    assert_eq!(c.points_px, want);
}

#[test]
fn disk_contour_is_on_the_circle_and_spread_around_it() {
    let v = vision();
    let mut img = floor();
    fill_disk(&mut img, 320.0, 240.0, 80.0, SAND);
    let f = v.frame(&img).expect("frame");
    let c = v.push_feature(&f, Roi::whole(W, H)).expect("contour");
    assert_eq!(c.len(), 10);
    for p in &c.points_px {
        let r = ((p[0] - 320.0).powi(2) + (p[1] - 240.0).powi(2)).sqrt();
        assert!((78.5..=80.5).contains(&r), "sample {p:?} at r = {r}");
    }
    // A closed loop: ten distinct samples, about 2 pi 80 / 10 ~ 50 px apart.
    for (i, a) in c.points_px.iter().enumerate() {
        for b in &c.points_px[i + 1..] {
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            assert!(d > 30.0, "samples {a:?} and {b:?} are {d:.1} px apart");
        }
    }
    // Sorted by v.
    assert!(c.points_px.windows(2).all(|w| w[0][1] <= w[1][1]));
}

#[test]
fn sand_fraction_of_a_drawn_bed() {
    let v = vision();
    let f = v.frame(&sand_left(300)).expect("frame");
    assert!((f.sand_fraction() - 300.0 / 640.0).abs() < 1e-12);
}

#[test]
fn tool_centroid_and_not_visible_reasons() {
    let v = vision();
    let f = v.frame(&sand_left(300)).expect("frame");
    match f.tool() {
        ToolDetection::Visible(b) => {
            assert!((b.centroid_px[0] - 494.5).abs() < 1e-9);
            assert!((b.centroid_px[1] - 279.5).abs() < 1e-9);
            // The opening with a 3 x 3 cross rounds off the four corner pixels.
            assert_eq!(b.area_px, 50 * 40 - 4);
            assert_eq!(b.bbox, Roi::new(470, 260, 50, 40));
        }
        other => panic!("tool not found: {other:?}"),
    }
    assert_eq!(v.detect_tool(&sand_left(300)).expect("valid"), *f.tool());
    let mut no_tool = floor();
    fill_rect(&mut no_tool, 0, 0, 300, H, SAND);
    let f = v.frame(&no_tool).expect("frame");
    assert_eq!(
        *f.tool(),
        ToolDetection::NotVisible(ToolNotVisible::NoBluePixels)
    );
    fill_rect(&mut no_tool, 500, 100, 510, 110, TOOL);
    let f = v.frame(&no_tool).expect("frame");
    assert!(
        matches!(
            f.tool(),
            ToolDetection::NotVisible(ToolNotVisible::TooSmall {
                largest_area_px: 96,
                ..
            })
        ),
        "{:?}",
        f.tool()
    );
}

/// Current: sand on columns 0..300. Desired: the same with the block 250..300 x 150..250
/// pushed away (floor), and the tool parked 3 px further right.
fn notch_pair() -> (image::RgbImage, image::RgbImage) {
    let current = sand_left(300);
    let mut desired = floor();
    fill_rect(&mut desired, 0, 0, 300, H, SAND);
    fill_rect(&mut desired, 250, 150, 300, 250, FLOOR);
    draw_tool(&mut desired, 3);
    (current, desired)
}

#[test]
fn roi_is_the_bounding_box_of_the_pushed_region() {
    let (current, desired) = notch_pair();
    let mut p = Params::default();
    p.roi.padding_px = 0;
    let v = Vision::new(p, Workspace::whole_image()).expect("valid");
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    assert_eq!(
        v.identify_roi(&fc, &fd).expect("roi"),
        Some(Roi::new(250, 150, 50, 100))
    );
    // Padded by the default 10 px.
    let v = vision();
    assert_eq!(
        v.identify_roi(&fc, &fd).expect("roi"),
        Some(Roi::new(240, 140, 70, 120))
    );
    // Nothing changed, no ROI.
    assert_eq!(v.identify_roi(&fc, &fc).expect("roi"), None);
}

#[test]
fn push_features_of_the_notch() {
    let (current, desired) = notch_pair();
    let v = vision();
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..8 {
        let pf = v
            .push_features(&fc, &fd, &mut rng(seed))
            .expect("features")
            .expect("a ROI");
        assert_eq!(pf.roi, Roi::new(240, 140, 70, 120));
        // Clipped to mu(dv) = 100 px, same width, inside the ROI.
        let c = pf.clipped_roi;
        assert_eq!((c.u_px, c.width_px, c.height_px), (240, 70, 100));
        assert!((140..=160).contains(&c.v_px));
        seen.insert(c.v_px);
        // The current contour is the straight edge, inside the clipped ROI.
        assert!(pf.current.points_px.iter().all(|p| p[0] == 299.0));
        assert!(
            pf.current
                .points_px
                .iter()
                .all(|p| p[1] > f64::from(c.v_px) && p[1] < f64::from(c.v_px + 99))
        );
        // d(current, near) = min(d, mu(d)).
        let d_near =
            sandservo_controller::vision::mean_pair_distance_px(&pf.current, &pf.near.near_px)
                .expect("same N");
        assert!((d_near - pf.near.distance_px.min(42.0)).abs() < 1e-9);
        // Same seed, same features.
        let again = v
            .push_features(&fc, &fd, &mut rng(seed))
            .expect("features")
            .expect("a ROI");
        assert_eq!(pf, again);
    }
    assert!(seen.len() > 1, "the clipped ROI is chosen at random");
}

/// Uniform textured sand; `changes` darken whole tap cells `(col, row, by)` in the desired image.
fn tap_pair(changes: &[(u32, u32, u8)]) -> (image::RgbImage, image::RgbImage) {
    let mut current = floor();
    fill_rect(&mut current, 0, 0, W, H, SAND);
    add_noise(&mut current, 10, 7);
    let mut desired = current.clone();
    let cell_w = f64::from(W) / 21.0;
    for &(col, row, by) in changes {
        let u0 = (f64::from(col) * cell_w).ceil() as u32;
        let u1 = (f64::from(col + 1) * cell_w).floor() as u32;
        for v in row * 40..(row + 1) * 40 {
            for u in u0..u1 {
                let p = desired.get_pixel_mut(u, v);
                for c in &mut p.0 {
                    *c = c.saturating_sub(by);
                }
            }
        }
    }
    (current, desired)
}

#[test]
fn tap_cell_is_the_one_that_was_changed() {
    let (current, desired) = tap_pair(&[(5, 3, 60), (15, 8, 30)]);
    let v = vision();
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    assert_eq!((fc.tap_image().cols, fc.tap_image().rows), (21, 12));
    let t = v.tap_target(&fc, &fd, &mut rng(0)).expect("target");
    assert_eq!(t.cell, [5, 3]);
    assert_eq!(t.ties, 1);
    let cw = 640.0 / 21.0;
    assert!((t.at_px[0] - 5.5 * cw).abs() < 1e-9 && (t.at_px[1] - 140.0).abs() < 1e-9);
    // With the first cell outside the workspace, the second is chosen.
    let ws = Workspace::polygon(vec![
        [320.0, 0.0],
        [640.0, 0.0],
        [640.0, 480.0],
        [320.0, 480.0],
    ])
    .expect("valid");
    let v = Vision::new(Params::default(), ws).expect("valid");
    let t = v.tap_target(&fc, &fd, &mut rng(0)).expect("target");
    assert_eq!(t.cell, [15, 8]);
}

#[test]
fn tap_ties_are_broken_at_random_with_the_seed() {
    let (current, desired) = tap_pair(&[(2, 2, 50), (10, 6, 50)]);
    // Same texture under both changes would be needed for an exact tie; allow a tolerance.
    let mut p = Params::default();
    p.tap.tie_tolerance = 1.0;
    let v = Vision::new(p, Workspace::whole_image()).expect("valid");
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    let mut cells = std::collections::BTreeSet::new();
    for seed in 0..32 {
        let t = v.tap_target(&fc, &fd, &mut rng(seed)).expect("target");
        assert_eq!(t.ties, 2);
        assert_eq!(t, v.tap_target(&fc, &fd, &mut rng(seed)).expect("target"));
        cells.insert(t.cell);
    }
    assert_eq!(cells.into_iter().collect::<Vec<_>>(), vec![[2, 2], [10, 6]]);
}

#[test]
fn bare_floor_is_no_tap_target() {
    // Sand left of u = 300; in `I*` a floor cell right of it differs by more than a sand
    // cell does (lit by 40 grey levels, still floor; the sand cell darkened by 20): the tap
    // goes to the sand.
    let mut current = sand_left(300);
    add_noise(&mut current, 10, 7);
    let mut desired = current.clone();
    for (u0, v0, lit, by) in [(610, 320, 40u8, 0u8), (93, 120, 0, 20)] {
        for v in v0..v0 + 40 {
            for u in u0..(u0 + 28).min(W) {
                for c in &mut desired.get_pixel_mut(u, v).0 {
                    *c = c.saturating_add(lit).saturating_sub(by);
                }
            }
        }
    }
    let v = vision();
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    assert_eq!(
        v.tap_target(&fc, &fd, &mut rng(0)).expect("target").cell,
        [3, 3]
    );
    // No sand anywhere: nothing to tap, said as such.
    let bare = v.frame(&floor()).expect("frame");
    assert!(matches!(
        v.tap_target(&bare, &bare, &mut rng(0)),
        Err(sandservo_controller::ControllerError::NoSand { .. })
    ));
}

/// Textured sand with whole tap cells `(col, row, by)` darkened by `by` grey levels: against
/// the undarkened image, cell `(col, row)` differs by `by`.
fn darkened(changes: &[(u32, u32, u8)]) -> image::RgbImage {
    let (_, img) = tap_pair(changes);
    img
}

/// The cells a run of taps `decide_tap` picks on the images `currents` in turn, against the
/// undarkened desired image, under `retap`.
fn tapped_cells(retap: Retap, currents: &[Vec<(u32, u32, u8)>]) -> Vec<[usize; 2]> {
    let mut p = Params::default();
    p.tap.retap = retap;
    let v = Vision::new(p, Workspace::whole_image()).expect("valid");
    let desired = v.frame(&darkened(&[])).expect("frame");
    let mut memory = TapMemory::default();
    currents
        .iter()
        .map(|changes| {
            let now = v.frame(&darkened(changes)).expect("frame");
            match decide_tap(&v, &now, &desired, &mut memory, &mut rng(0)).expect("decided") {
                TapOutcome::Tap { target, .. } => target.cell,
                TapOutcome::Nothing { reason } => panic!("no tap: {reason}"),
            }
        })
        .collect()
}

#[test]
fn a_tapped_cell_waits_until_its_difference_rises() {
    let (a, b, c) = ([5, 3], [12, 7], [17, 2]);
    // A's tap lowers its difference 60 -> 50, still the largest: eq. 13 and the gain rule tap
    // it again; `until_risen` goes on to B.
    let first_two = vec![
        vec![(5, 3, 60), (12, 7, 40), (17, 2, 20)],
        vec![(5, 3, 50), (12, 7, 40), (17, 2, 20)],
    ];
    assert_eq!(tapped_cells(Retap::Always, &first_two), vec![a, a]);
    assert_eq!(
        tapped_cells(Retap::UnlessGained { gain_grey: 1.0 }, &first_two),
        vec![a, a]
    );
    assert_eq!(tapped_cells(Retap::UntilRisen, &first_two), vec![a, b]);
    // After B's tap, A's difference has risen by 6 (> `readmit_change`, 3) since its tap left
    // it at 50: sand came back, A is tapped again.
    let mut risen = first_two.clone();
    risen.push(vec![(5, 3, 56), (12, 7, 30), (17, 2, 20)]);
    assert_eq!(tapped_cells(Retap::UntilRisen, &risen), vec![a, b, a]);
    // Fallen by 5 instead (a neighbour's tap took shade off it): A is still done with, and so
    // is B; C is next.
    let mut fallen = first_two.clone();
    fallen.push(vec![(5, 3, 45), (12, 7, 30), (17, 2, 20)]);
    assert_eq!(tapped_cells(Retap::UntilRisen, &fallen), vec![a, b, c]);
    // When every cell that differs is done with, eq. 13 over all of them again.
    let mut all_done = first_two;
    all_done.push(vec![(5, 3, 45), (12, 7, 30)]);
    assert_eq!(tapped_cells(Retap::UntilRisen, &all_done), vec![a, b, a]);
}

#[test]
fn workspace_restricts_the_contour_and_the_roi() {
    let ws = Workspace::polygon(vec![[0.0, 0.0], [640.0, 0.0], [640.0, 240.0], [0.0, 240.0]])
        .expect("valid");
    let v = Vision::new(Params::default(), ws).expect("valid");
    let f = v.frame(&sand_left(300)).expect("frame");
    let c = v.push_feature(&f, Roi::whole(W, H)).expect("contour");
    assert!(c.points_px.iter().all(|p| p[0] == 299.0 && p[1] <= 240.0));
    assert_eq!(c.points_px.last().map(|p| p[1]), Some(240.0));
    // A pushed region entirely outside the workspace is no ROI.
    let current = sand_left(300);
    let mut desired = floor();
    fill_rect(&mut desired, 0, 0, 300, H, SAND);
    fill_rect(&mut desired, 250, 300, 300, 400, FLOOR);
    draw_tool(&mut desired, 0);
    let (fc, fd) = (
        v.frame(&current).expect("frame"),
        v.frame(&desired).expect("frame"),
    );
    assert_eq!(v.identify_roi(&fc, &fd).expect("roi"), None);
}
