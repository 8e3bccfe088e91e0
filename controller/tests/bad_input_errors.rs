//! Bad input gives a typed `ControllerError`, never a panic: empty images, images of different
//! sizes or channel counts, ROIs outside the image, images without sand or without a sand/floor
//! boundary, and unusable parameters.

// `e(I, I) = 0` exactly is the contract.
#![allow(clippy::float_cmp)]

mod common;

use common::*;
use image::{DynamicImage, GrayImage, RgbImage};
use sandservo_controller::metrics::{image_error, image_error_dynamic, image_error_rgb, mask_iou};
use sandservo_controller::params::ErrorParams;
use sandservo_controller::vision::{Roi, Vision, Workspace};
use sandservo_controller::{ControllerError, Params};

fn vision() -> Vision {
    Vision::new(Params::default(), Workspace::whole_image()).expect("defaults")
}

#[test]
fn empty_images() {
    let v = vision();
    assert!(matches!(
        v.frame(&RgbImage::new(0, 0)),
        Err(ControllerError::EmptyImage { .. })
    ));
    assert!(matches!(
        v.frame(&RgbImage::new(640, 0)),
        Err(ControllerError::EmptyImage { .. })
    ));
    let p = ErrorParams::default();
    assert!(matches!(
        image_error(&GrayImage::new(0, 0), &GrayImage::new(0, 0), &p),
        Err(ControllerError::EmptyImage { .. })
    ));
    assert!(matches!(
        mask_iou(&GrayImage::new(0, 3), &GrayImage::new(0, 3)),
        Err(ControllerError::EmptyImage { .. })
    ));
}

#[test]
fn size_mismatch() {
    let v = vision();
    let big = v.frame(&sand_left(300)).expect("frame");
    let small = v
        .frame(&image::imageops::thumbnail(&sand_left(300), 320, 240))
        .expect("frame");
    let mismatch = |r: Result<(), ControllerError>| {
        assert!(
            matches!(r, Err(ControllerError::SizeMismatch { .. })),
            "{r:?}"
        );
    };
    mismatch(v.image_error(&big, &small).map(drop));
    mismatch(v.identify_roi(&big, &small).map(drop));
    mismatch(v.tap_target(&big, &small, &mut rng(0)).map(drop));
    mismatch(v.push_features(&big, &small, &mut rng(0)).map(drop));
    let p = ErrorParams::default();
    mismatch(image_error_rgb(&RgbImage::new(4, 4), &RgbImage::new(4, 5), &p).map(drop));
    mismatch(mask_iou(&GrayImage::new(4, 4), &GrayImage::new(5, 4)).map(drop));
}

#[test]
fn channel_mismatch_and_unsupported_formats() {
    let p = ErrorParams::default();
    let rgb = DynamicImage::ImageRgb8(sand_left(300));
    let grey = DynamicImage::ImageLuma8(rgb.to_luma8());
    assert!(matches!(
        image_error_dynamic(&rgb, &grey, &p),
        Err(ControllerError::ChannelMismatch {
            current: 3,
            desired: 1,
            ..
        })
    ));
    assert_eq!(image_error_dynamic(&grey, &grey, &p).expect("same"), 0.0);
    let rgba = DynamicImage::ImageRgba8(rgb.to_rgba8());
    assert_eq!(
        image_error_dynamic(&rgba, &rgb, &p).expect("alpha ignored"),
        0.0
    );
    let deep = DynamicImage::ImageRgb16(rgb.to_rgb16());
    assert!(matches!(
        image_error_dynamic(&deep, &deep, &p),
        Err(ControllerError::UnsupportedFormat { .. })
    ));
}

#[test]
fn roi_outside_the_image() {
    let v = vision();
    let f = v.frame(&sand_left(300)).expect("frame");
    for roi in [
        Roi::new(600, 0, 100, 10),
        Roi::new(0, 0, 0, 10),
        Roi::new(0, 479, 10, 2),
        Roi::new(u32::MAX, 0, 2, 2),
    ] {
        assert!(
            matches!(
                v.push_feature(&f, roi),
                Err(ControllerError::RoiOutsideImage { .. })
            ),
            "{roi:?}"
        );
    }
}

#[test]
fn no_sand_and_no_boundary() {
    let v = vision();
    let bare = v.frame(&floor()).expect("frame");
    assert!(matches!(
        v.push_feature(&bare, Roi::whole(W, H)),
        Err(ControllerError::NoSand { .. })
    ));
    // Sand everywhere in the ROI: its contour only follows the ROI's edge.
    let f = v.frame(&sand_left(300)).expect("frame");
    assert!(matches!(
        v.push_feature(&f, Roi::new(0, 0, 200, 200)),
        Err(ControllerError::NoBoundary { .. })
    ));
}

#[test]
fn unusable_parameters() {
    let mut p = Params::default();
    p.contour.samples = 1;
    assert!(matches!(
        Vision::new(p, Workspace::whole_image()),
        Err(ControllerError::InvalidParam {
            name: "contour.samples",
            ..
        })
    ));
    let mut p = Params::default();
    p.error.bins = 1;
    assert!(Vision::new(p, Workspace::whole_image()).is_err());
    let mut p = Params::default();
    p.segmentation.sand.h_max = 200;
    assert!(Vision::new(p, Workspace::whole_image()).is_err());
    let mut p = Params::default();
    p.push.mean_distance_px = f64::NAN;
    assert!(Vision::new(p, Workspace::whole_image()).is_err());
    assert!(Workspace::polygon(vec![[0.0, 0.0], [f64::INFINITY, 1.0], [2.0, 2.0]]).is_err());
    assert!(serde_json::from_str::<Params>(r#"{"contour": {"samplez": 3}}"#).is_err());
    let p: Params =
        serde_json::from_str(r#"{"tap": {"retap": {"rule": "unless_gained", "gain_grey": -1}}}"#)
            .expect("parses");
    assert!(matches!(
        Vision::new(p, Workspace::whole_image()),
        Err(ControllerError::InvalidParam {
            name: "tap.retap.gain_grey",
            ..
        })
    ));
    assert!(serde_json::from_str::<Params>(r#"{"tap": {"retap": {"rule": "once"}}}"#).is_err());
    let p = ErrorParams {
        bins: 300,
        ..ErrorParams::default()
    };
    let g = GrayImage::new(4, 4);
    assert!(matches!(
        image_error(&g, &g, &p),
        Err(ControllerError::InvalidParam { .. })
    ));
}
