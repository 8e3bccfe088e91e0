//! The paper's image strip: `I_1` framed red, every `I_k` with the action decided on it drawn
//! on it (a push as an arrow from `S` to `E`, a tap as the tool's footprint box at `T`), and
//! `I*` framed green, as thumbnails in rows.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use image::RgbImage;
use image::imageops::{self, FilterType};
use plotters::prelude::*;
use sandservo_controller::shaping::RunSummary;

use super::data::{ActionRow, RunReportData};

/// Thumbnail width, px (a third of the paper's 640 px camera).
const TILE_W_PX: u32 = 240;
/// Thumbnails per row.
const COLUMNS: u32 = 5;
/// Space between thumbnails, px.
const GAP_PX: u32 = 10;
/// Room for the caption above each thumbnail, px.
const LABEL_PX: u32 = 22;
/// Push arrows.
const PUSH_COLOUR: RGBColor = RGBColor(255, 140, 0);
/// Tap boxes.
const TAP_COLOUR: RGBColor = RGBColor(230, 0, 200);

struct Tile<'a> {
    image: RgbImage,
    label: String,
    frame: Option<RGBColor>,
    action: Option<&'a ActionRow>,
}

/// Writes the strip to `path`; `false` (and nothing written) when the folder holds no image.
pub fn write_strip(
    dir: &Path,
    summary: &RunSummary,
    data: &RunReportData,
    path: &Path,
) -> Result<bool> {
    let mut tiles = Vec::new();
    for (&k, &e) in data.k.iter().zip(&data.error) {
        let p = dir.join(format!("iter_{k:03}.png"));
        if !p.exists() {
            continue;
        }
        let image = image::open(&p)
            .with_context(|| format!("reading {}", p.display()))?
            .to_rgb8();
        tiles.push(Tile {
            image,
            label: format!("I_{k}   e = {e:.3}"),
            frame: (k == 1).then_some(RED),
            action: data.actions.iter().find(|a| a.k == k),
        });
    }
    let desired = dir.join("desired.png");
    if desired.exists() {
        let image = image::open(&desired)
            .with_context(|| format!("reading {}", desired.display()))?
            .to_rgb8();
        tiles.push(Tile {
            image,
            label: "I* (desired)".into(),
            frame: Some(GREEN),
            action: None,
        });
    }
    let Some(first) = tiles.first() else {
        return Ok(false);
    };
    let (w, h) = first.image.dimensions();
    let scale = f64::from(TILE_W_PX) / f64::from(w.max(1));
    let tile_h = ((f64::from(h) * scale).round() as u32).max(1);
    let n = tiles.len() as u32;
    let rows = n.div_ceil(COLUMNS);
    let width = COLUMNS.min(n) * (TILE_W_PX + GAP_PX) + GAP_PX;
    let height = rows * (tile_h + LABEL_PX + GAP_PX) + GAP_PX;
    let mut canvas = RgbImage::from_pixel(width, height, image::Rgb([255, 255, 255]));
    let origin = |i: u32| {
        let (c, r) = (i % COLUMNS, i / COLUMNS);
        (
            GAP_PX + c * (TILE_W_PX + GAP_PX),
            GAP_PX + r * (tile_h + LABEL_PX + GAP_PX) + LABEL_PX,
        )
    };
    for (i, t) in tiles.iter().enumerate() {
        let thumb = imageops::resize(&t.image, TILE_W_PX, tile_h, FilterType::Triangle);
        let (x, y) = origin(i as u32);
        imageops::overlay(&mut canvas, &thumb, i64::from(x), i64::from(y));
    }
    let footprint = [
        f64::from(summary.params.tap.footprint_width_px),
        f64::from(summary.params.tap.footprint_height_px),
    ];
    {
        let what = path.display().to_string();
        let err = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {what}: {e}");
        let root = BitMapBackend::with_buffer(&mut canvas, (width, height)).into_drawing_area();
        for (i, t) in tiles.iter().enumerate() {
            let (x, y) = origin(i as u32);
            let (x, y) = (x as i32, y as i32);
            let at = |p: [f64; 2]| (x + (p[0] * scale) as i32, y + (p[1] * scale) as i32);
            root.draw(&Text::new(
                t.label.clone(),
                (x, y - LABEL_PX as i32 + 3),
                ("sans-serif", 15).into_font(),
            ))
            .map_err(err)?;
            if let Some(c) = t.frame {
                for d in 0..3 {
                    root.draw(&Rectangle::new(
                        [
                            (x - 1 - d, y - 1 - d),
                            (x + TILE_W_PX as i32 + d, y + tile_h as i32 + d),
                        ],
                        c.stroke_width(1),
                    ))
                    .map_err(err)?;
                }
            }
            let Some(a) = t.action else { continue };
            match a.to_px {
                Some(end) => {
                    let (s, e) = (at(a.from_px), at(end));
                    root.draw(&PathElement::new(vec![s, e], PUSH_COLOUR.stroke_width(3)))
                        .map_err(err)?;
                    for head in arrow_head(s, e, 9.0) {
                        root.draw(&PathElement::new(
                            vec![e, head],
                            PUSH_COLOUR.stroke_width(3),
                        ))
                        .map_err(err)?;
                    }
                }
                None => {
                    let c = a.from_px;
                    let lo = at([c[0] - footprint[0] / 2.0, c[1] - footprint[1] / 2.0]);
                    let hi = at([c[0] + footprint[0] / 2.0, c[1] + footprint[1] / 2.0]);
                    root.draw(&Rectangle::new([lo, hi], TAP_COLOUR.stroke_width(2)))
                        .map_err(err)?;
                }
            }
        }
        root.present().map_err(err)?;
    }
    canvas
        .save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(true)
}

/// The two ends of an arrow head at `tip` for a shaft from `tail`, `len` px long, 25° off.
fn arrow_head(tail: (i32, i32), tip: (i32, i32), len: f64) -> [(i32, i32); 2] {
    let (dx, dy) = (f64::from(tail.0 - tip.0), f64::from(tail.1 - tip.1));
    let n = dx.hypot(dy);
    if n < 1e-9 {
        return [tip, tip];
    }
    let (ux, uy) = (dx / n, dy / n);
    let rot = |a: f64| {
        let (s, c) = a.sin_cos();
        (
            tip.0 + (len * (c * ux - s * uy)).round() as i32,
            tip.1 + (len * (s * ux + c * uy)).round() as i32,
        )
    };
    let a = 25f64.to_radians();
    [rot(a), rot(-a)]
}
