//! Real pushes as data: the JSON-lines format of `shared/real/pushes/cases.jsonl` (one push a
//! line), read and checked line by line before any work, so that a bad line is refused with
//! its number and the field named.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// Image size the cases' pixels are in (the paper's 640 x 480 top-down camera).
pub const IMAGE_SIZE_PX: [u32; 2] = [640, 480];

/// Largest cases file read, bytes (64 MiB: 58 cases are 60 KiB).
pub const MAX_CASES_FILE_BYTES: u64 = 64 << 20;

/// Most points read in one polyline of a case.
pub const MAX_POINTS: usize = 10_000;

/// One real push: the sand's edge before and after it and the tool tip's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushCase {
    /// The case's name (unique in a file).
    pub id: String,
    /// The recording's user, where known (the cross-validation's folds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub user: Option<u32>,
    /// First and last image index of the push, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<[u64; 2]>,
    /// The tool tip's centroid at the first frame, px.
    pub start_px: [f64; 2],
    /// The tool tip's centroid at the last frame, px.
    pub end_px: [f64; 2],
    /// The tip's centroid at every frame from the first to the last, px (may be empty: the
    /// push is then the straight segment from `start_px` to `end_px`).
    #[serde(default)]
    pub tool_path_px: Vec<[f64; 2]>,
    /// The sand's edge before the push, ordered along the edge, px.
    pub before_px: Vec<[f64; 2]>,
    /// The sand's edge after the push (the tool still in place), px; absent for pushes to be
    /// replayed and scored elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_px: Option<Vec<[f64; 2]>>,
}

impl PushCase {
    /// The push's unit direction in the image (from `start_px` to `end_px`).
    pub fn direction(&self) -> [f64; 2] {
        let d = [
            self.end_px[0] - self.start_px[0],
            self.end_px[1] - self.start_px[1],
        ];
        let l = d[0].hypot(d[1]);
        [d[0] / l, d[1] / l]
    }

    /// The push's length, px.
    pub fn length_px(&self) -> f64 {
        (self.end_px[0] - self.start_px[0]).hypot(self.end_px[1] - self.start_px[1])
    }

    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if self.id.trim().is_empty() {
            bail!("field `id`: must not be empty");
        }
        point("start_px", self.start_px)?;
        point("end_px", self.end_px)?;
        // Finite points (checked above) give a finite length.
        if self.length_px() < 1.0 {
            bail!(
                "fields `start_px`, `end_px`: the push has length {:.3} px (at least 1 px is \
                 needed to have a direction)",
                self.length_px()
            );
        }
        polyline("tool_path_px", &self.tool_path_px, 0)?;
        polyline("before_px", &self.before_px, 2)?;
        if let Some(after) = &self.after_px {
            polyline("after_px", after, 2)?;
        }
        Ok(())
    }
}

fn point(field: &str, p: [f64; 2]) -> Result<()> {
    let [w, h] = IMAGE_SIZE_PX.map(f64::from);
    if !(p[0].is_finite() && p[1].is_finite()) {
        bail!("field `{field}`: {p:?} is not finite");
    }
    if p[0] < 0.0 || p[0] > w - 1.0 || p[1] < 0.0 || p[1] > h - 1.0 {
        bail!("field `{field}`: {p:?} lies outside the {w} x {h} px image");
    }
    Ok(())
}

fn polyline(field: &str, points: &[[f64; 2]], min: usize) -> Result<()> {
    if points.len() < min {
        bail!(
            "field `{field}`: {} point(s); at least {min} are needed",
            points.len()
        );
    }
    if points.len() > MAX_POINTS {
        bail!(
            "field `{field}`: {} points; at most {MAX_POINTS} are read",
            points.len()
        );
    }
    for (i, p) in points.iter().enumerate() {
        point(&format!("{field}[{i}]"), *p)?;
    }
    // Points closer than a hundredth of a pixel are one point: no edge through them.
    let same = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 0.01;
    if min >= 2 && points.windows(2).all(|w| same(w[0], w[1])) {
        bail!("field `{field}`: all its points are the same: no edge");
    }
    Ok(())
}

/// Parses and checks one line of a cases file.
pub fn parse_case(line: &str) -> Result<PushCase> {
    let value: serde_json::Value = serde_json::from_str(line).context("malformed JSON")?;
    let serde_json::Value::Object(map) = &value else {
        bail!("not a JSON object");
    };
    const KNOWN: [&str; 8] = [
        "id",
        "user",
        "frames",
        "start_px",
        "end_px",
        "tool_path_px",
        "before_px",
        "after_px",
    ];
    if let Some(unknown) = map.keys().find(|k| !KNOWN.contains(&k.as_str())) {
        bail!(
            "unknown field `{unknown}` (the fields are {})",
            KNOWN.join(", ")
        );
    }
    for field in ["id", "start_px", "end_px", "before_px"] {
        if !map.contains_key(field) {
            bail!("field `{field}` is missing");
        }
    }
    // Each field on its own, so that a wrong type names its field.
    for (field, v) in map {
        let ok = match field.as_str() {
            "id" => v.is_string(),
            "user" => v.is_u64() && v.as_u64().is_some_and(|u| u <= u64::from(u32::MAX)),
            "frames" => serde_json::from_value::<[u64; 2]>(v.clone()).is_ok(),
            "start_px" | "end_px" => serde_json::from_value::<[f64; 2]>(v.clone()).is_ok(),
            _ => serde_json::from_value::<Vec<[f64; 2]>>(v.clone()).is_ok(),
        };
        if !ok {
            let want = match field.as_str() {
                "id" => "a string",
                "user" => "a non-negative integer",
                "frames" => "[first, last] frame indices",
                "start_px" | "end_px" => "a pixel [u, v]",
                _ => "a list of pixels [[u, v], ...]",
            };
            bail!("field `{field}`: expected {want}, got {v}");
        }
    }
    let case: PushCase = serde_json::from_value(value).context("reading the case")?;
    case.validate()?;
    Ok(case)
}

/// Reads and checks a whole cases file (JSON lines; blank lines skipped): every line is
/// checked, and ids must be unique, before anything is returned.
pub fn read_cases(path: &Path) -> Result<Vec<PushCase>> {
    let text = crate::scenes::read_text_capped(path, MAX_CASES_FILE_BYTES)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("reading cases {}", path.display()))?;
    let mut cases: Vec<PushCase> = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let case =
            parse_case(line).with_context(|| format!("{} line {}", path.display(), i + 1))?;
        if let Some(first) = seen.insert(case.id.clone(), i + 1) {
            bail!(
                "{} line {}: field `id`: `{}` is also the id of line {first}",
                path.display(),
                i + 1,
                case.id
            );
        }
        cases.push(case);
    }
    if cases.is_empty() {
        bail!("{}: no cases", path.display());
    }
    Ok(cases)
}
