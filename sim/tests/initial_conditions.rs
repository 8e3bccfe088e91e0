//! Every initial-condition builder of the scene files (the paper's starts: a flat bed with a
//! straight contour, one pile in the upper part, two piles on the sides, loose rough sand, a
//! wide low pile, a thin high pile) gives a seeded, settled bed whose ground-truth heightmap
//! has the intended shape, and loses no grain.

use sandservo_scenes::{InitialSand, MaterialSpec, Pile, RegionM};
use sandservo_sim::{SandMaterial, SandWorld, SandboxView, init};

const BOX: [f64; 2] = [0.16, 0.12];

fn settled(initial: &InitialSand, seed: u64) -> SandWorld {
    let material = SandMaterial::from_spec(&MaterialSpec::default()).expect("valid");
    let centers =
        init::grain_centers(initial, None, material.grain_radius_m, BOX, seed).expect("grains");
    assert!(!centers.is_empty(), "{initial:?} makes grains");
    let mut w = SandWorld::builder(
        material,
        SandboxView {
            inner_size_m: [BOX[0] as f32, BOX[1] as f32],
            wall_height_m: 0.06,
            wall_thickness_m: 0.01,
        },
        &centers,
    )
    .base_yaw_rad(std::f64::consts::PI)
    .seed(seed)
    .tool_start_m([0.07, 0.05, 0.08])
    .build()
    .expect("valid world");
    w.settle(0.4, 1.5).expect("settles");
    assert_eq!(w.grains_accounting().lost, 0);
    w
}

fn whole() -> RegionM {
    RegionM {
        x_m: [-0.08, 0.08],
        y_m: [-0.06, 0.06],
    }
}

fn pile(center_m: [f64; 2], radius_m: f64, height_m: f64) -> Pile {
    Pile {
        center_m,
        radius_m,
        height_m,
    }
}

#[test]
fn flat_bed_has_its_height_and_a_straight_contour() {
    let initial = InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.08, 0.0],
            y_m: [-0.06, 0.06],
        },
        height_m: 0.02,
        surface: None,
    };
    let w = settled(&initial, 1);
    let hm = w.heightmap(0.002);
    let mean = hm.mean_in([-0.07, -0.01], [-0.05, 0.05]);
    assert!((mean - 0.02).abs() < 0.005, "bed height {mean}");
    assert!(
        hm.mean_in([0.01, 0.08], [-0.06, 0.06]) < 0.001,
        "nothing past the contour"
    );
}

#[test]
fn piles_are_higher_in_the_middle_than_at_their_feet() {
    let cases = [
        (
            "one pile in the upper part",
            vec![pile([0.0, 0.03], 0.035, 0.035)],
        ),
        (
            "two piles on the sides",
            vec![
                pile([-0.05, 0.0], 0.025, 0.03),
                pile([0.05, 0.0], 0.025, 0.03),
            ],
        ),
        ("wide low pile", vec![pile([0.0, 0.0], 0.06, 0.015)]),
        ("thin high pile", vec![pile([0.0, 0.0], 0.022, 0.045)]),
    ];
    for (name, piles) in cases {
        let initial = InitialSand::Piles {
            region: whole(),
            base_height_m: 0.0,
            piles: piles.clone(),
            surface: None,
        };
        let w = settled(&initial, 2);
        let hm = w.heightmap(0.002);
        for p in &piles {
            let top = hm.mean_in(
                [p.center_m[0] - 0.005, p.center_m[0] + 0.005],
                [p.center_m[1] - 0.005, p.center_m[1] + 0.005],
            );
            let foot = hm.at(p.center_m[0] + p.radius_m * 1.3, p.center_m[1]);
            eprintln!(
                "{name}: top {:.1} mm (asked {:.1}), foot {:.1} mm",
                top * 1e3,
                p.height_m * 1e3,
                foot * 1e3
            );
            assert!(
                top > 0.6 * p.height_m,
                "{name}: top {top} for {}",
                p.height_m
            );
            assert!(top > foot + 0.008, "{name}: top {top}, foot {foot}");
        }
    }
}

#[test]
fn loose_sand_is_rough_and_seeded() {
    let initial = InitialSand::Loose {
        region: whole(),
        mean_height_m: 0.012,
        roughness_m: 0.008,
        surface: None,
    };
    let a = init::grain_centers(&initial, None, 0.003, BOX, 9).expect("grains");
    assert_eq!(
        a,
        init::grain_centers(&initial, None, 0.003, BOX, 9).expect("grains"),
        "same seed, same sand"
    );
    assert_ne!(
        a,
        init::grain_centers(&initial, None, 0.003, BOX, 10).expect("grains"),
        "another seed, other sand"
    );
    let w = settled(&initial, 9);
    let hm = w.heightmap(0.004);
    let n = hm.height_m.len() as f64;
    let mean = hm.height_m.iter().sum::<f64>() / n;
    let std = (hm.height_m.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / n).sqrt();
    eprintln!(
        "loose sand: mean {:.1} mm, std {:.1} mm",
        mean * 1e3,
        std * 1e3
    );
    assert!(std > 0.002, "rough surface, std {std}");
    assert!((mean - 0.012).abs() < 0.006, "mean {mean}");
}
