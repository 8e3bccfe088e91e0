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

/// The contour file of a dataset folder (the paper's name).
pub const CONTOURS_FILE: &str = "U_push_contours_V3.txt";

/// The push file of a dataset folder (the paper's name).
pub const ACTIONS_FILE: &str = "Y_push_V3.txt";

/// A dataset folder's triplets: contour pairs (before, after) and the pushes, line by line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triplets {
    /// Per triplet the contour before and after the push.
    pub pairs: Vec<(Contour, Contour)>,
    /// Per triplet `[u_S, v_S, u_E, v_E]`, px.
    pub actions: Vec<[f64; 4]>,
}

/// Reads a dataset folder ([`CONTOURS_FILE`] and [`ACTIONS_FILE`], `n` points per contour);
/// the two files must have as many lines.
pub fn read_dir(dir: &Path, n: usize) -> Result<Triplets, DatasetError> {
    let pairs = read_contours(&dir.join(CONTOURS_FILE), n)?;
    let actions_path = dir.join(ACTIONS_FILE);
    let actions = read_actions(&actions_path)?;
    if actions.len() != pairs.len() {
        return Err(DatasetError::Read {
            file: actions_path.display().to_string(),
            message: format!(
                "{} pushes for the {} contour pairs of {CONTOURS_FILE} (one line each)",
                actions.len(),
                pairs.len()
            ),
        });
    }
    Ok(Triplets { pairs, actions })
}

/// A coordinate as the files hold it: an integer when it is one (the human data's pixels),
/// else the shortest decimal that reads back exactly.
fn format_coordinate(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x}")
    }
}

/// The lines of triplets in the dataset format (tab-separated): `(contours, actions)`.
pub fn format_triplets(t: &Triplets) -> (String, String) {
    let mut contours = String::new();
    let mut actions = String::new();
    for ((before, after), action) in t.pairs.iter().zip(&t.actions) {
        let row: Vec<String> = before
            .points_px
            .iter()
            .chain(&after.points_px)
            .flatten()
            .map(|&x| format_coordinate(x))
            .collect();
        contours.push_str(&row.join("\t"));
        contours.push('\n');
        let row: Vec<String> = action.iter().map(|&x| format_coordinate(x)).collect();
        actions.push_str(&row.join("\t"));
        actions.push('\n');
    }
    (contours, actions)
}

/// Appends triplets to a dataset folder (created if missing): both files grow by the same
/// lines, so the folder stays a valid dataset.
pub fn append_dir(dir: &Path, t: &Triplets) -> Result<(), DatasetError> {
    use std::io::Write;
    let io = |path: &Path, e: std::io::Error| DatasetError::Read {
        file: path.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let (contours, actions) = format_triplets(t);
    for (name, text) in [(CONTOURS_FILE, contours), (ACTIONS_FILE, actions)] {
        let path = dir.join(name);
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| io(&path, e))?;
        f.write_all(text.as_bytes()).map_err(|e| io(&path, e))?;
        f.sync_all().map_err(|e| io(&path, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_triplets_read_back_exactly_and_append() {
        let c = |k: f64| {
            Contour::new(
                (0..3)
                    .map(|i| [100.0 + k, 10.5 * f64::from(i) + k / 3.0])
                    .collect(),
            )
        };
        let t = Triplets {
            pairs: vec![(c(0.0), c(1.0)), (c(2.0), c(3.0))],
            actions: vec![[1.0, 2.0, 3.25, 4.0], [5.0, 6.0, 7.0, 8.1]],
        };
        let dir = std::env::temp_dir().join(format!("sandservo-triplets-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        append_dir(&dir, &t).expect("writes");
        append_dir(&dir, &t).expect("appends");
        let back = read_dir(&dir, 3).expect("reads");
        assert_eq!(back.actions.len(), 4);
        assert_eq!(&back.actions[..2], &t.actions[..]);
        assert_eq!(back.pairs[3], t.pairs[1]);
        // Integers are written as integers, like the human data.
        let text = std::fs::read_to_string(dir.join(ACTIONS_FILE)).expect("text");
        assert!(text.starts_with("1\t2\t3.25\t4\n"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }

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
