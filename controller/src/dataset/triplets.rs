//! The triplet text formats of the human push dataset (module [`crate::dataset`]).

use std::path::Path;

use crate::vision::Contour;

/// Largest dataset file read, bytes (the paper's 3,539 triplets take ~1 MiB; 64 MiB leaves
/// room for bigger datasets and refuses a device or a wrong file before it fills memory).
pub const MAX_DATASET_FILE_BYTES: u64 = 64 << 20;

/// Largest pixel coordinate accepted (the camera's images are 640 x 480; a few times that
/// covers any camera, and refuses garbage that parses as a number).
pub const MAX_COORDINATE_PX: f64 = 10_000.0;

/// What is wrong with a dataset file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// The file could not be read, or is too large.
    #[error("{file}: {message}")]
    Read {
        /// The file.
        file: String,
        /// What failed.
        message: String,
    },
    /// A line does not hold what the format says.
    #[error("{file}, line {line}: {message}")]
    Line {
        /// The file.
        file: String,
        /// The line number, from 1.
        line: usize,
        /// What is wrong (names the token).
        message: String,
    },
}

/// The numbers of one line: every token a finite pixel coordinate in
/// `[-MAX_COORDINATE_PX, MAX_COORDINATE_PX]`.
fn numbers(line: &str) -> Result<Vec<f64>, String> {
    line.split_whitespace()
        .enumerate()
        .map(|(i, t)| match t.parse::<f64>() {
            Ok(v) if v.is_finite() && v.abs() <= MAX_COORDINATE_PX => Ok(v),
            Ok(v) => Err(format!(
                "token {} ({v}) is not a pixel coordinate (|u|, |v| <= {MAX_COORDINATE_PX})",
                i + 1
            )),
            Err(_) => Err(format!(
                "token {} ({:?}) is not a number",
                i + 1,
                t.chars().take(24).collect::<String>()
            )),
        })
        .collect()
}

/// One line of `U_push_contours`: the contours before and after, `n` points each.
pub fn parse_contours_line(line: &str, n: usize) -> Result<(Contour, Contour), String> {
    let v = numbers(line)?;
    if v.len() != 4 * n {
        return Err(format!(
            "{} numbers, want 4N = {} (two contours of N = {n} points)",
            v.len(),
            4 * n
        ));
    }
    let contour = |s: &[f64]| Contour::new(s.chunks(2).map(|c| [c[0], c[1]]).collect());
    Ok((contour(&v[..2 * n]), contour(&v[2 * n..])))
}

/// One line of `Y_push`: `[u_S, v_S, u_E, v_E]`, px.
pub fn parse_action_line(line: &str) -> Result<[f64; 4], String> {
    let v = numbers(line)?;
    match v[..] {
        [a, b, c, d] => Ok([a, b, c, d]),
        _ => Err(format!("{} numbers, want 4 (u_S v_S u_E v_E)", v.len())),
    }
}

/// Parses every non-blank line of `text` with `parse`; errors name `file` and the line.
pub fn parse_lines<T>(
    text: &str,
    file: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) -> Result<Vec<T>, DatasetError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            parse(l).map_err(|message| DatasetError::Line {
                file: file.to_string(),
                line: i + 1,
                message,
            })
        })
        .collect()
}

/// Reads a dataset file (UTF-8, at most [`MAX_DATASET_FILE_BYTES`]).
pub fn read_dataset_file(path: &Path) -> Result<String, DatasetError> {
    sandservo_scenes::read_text_capped(path, MAX_DATASET_FILE_BYTES).map_err(|message| {
        DatasetError::Read {
            file: path.display().to_string(),
            message,
        }
    })
}

/// The contour pairs of a `U_push_contours` file, `n` points per contour.
pub fn read_contours(path: &Path, n: usize) -> Result<Vec<(Contour, Contour)>, DatasetError> {
    let text = read_dataset_file(path)?;
    parse_lines(&text, &path.display().to_string(), |l| {
        parse_contours_line(l, n)
    })
}

/// The pushes of a `Y_push` file.
pub fn read_actions(path: &Path) -> Result<Vec<[f64; 4]>, DatasetError> {
    let text = read_dataset_file(path)?;
    parse_lines(&text, &path.display().to_string(), parse_action_line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_parse_or_name_the_token() {
        let (a, b) = parse_contours_line("1 2 3 4\t5 6 7 8", 2).expect("two points each");
        assert_eq!((a.len(), b.len()), (2, 2));
        assert!((a.points_px[1][0] - 3.0).abs() < 1e-12 && (b.points_px[1][1] - 8.0).abs() < 1e-12);
        let e = parse_contours_line("1 2 x 4 5 6 7 8", 2).expect_err("bad token");
        assert!(e.contains("token 3"), "{e}");
        assert!(
            parse_contours_line("1 2 3", 2)
                .expect_err("short")
                .contains("4N = 8")
        );
        assert!(
            parse_action_line("1 2 3 1e300")
                .expect_err("huge")
                .contains("token 4")
        );
        let a = parse_action_line(" 1 2 3 4 ").expect("ok");
        assert!(
            a.iter()
                .zip([1.0, 2.0, 3.0, 4.0])
                .all(|(x, y)| (x - y).abs() < 1e-12)
        );
        let e = parse_lines("1 2 3 4\n\n1 2 3\n", "Y.txt", parse_action_line).expect_err("l3");
        assert!(e.to_string().starts_with("Y.txt, line 3"), "{e}");
    }
}
