//! The paper's human push dataset (Sect. 5.4.1): its text formats, parsed with errors that name
//! the file, the line and the token.
//!
//! - [`triplets`]: `U_push_contours_V3.txt` (one line per triplet: the contour before and after
//!   the push, `N` points each, as `4N` whitespace-separated numbers) and `Y_push_V3.txt` (one
//!   line per triplet: the push's start and end pixels `u_S v_S u_E v_E`).
//! - [`stats`]: the dataset's `μ(d)`, `μ(Δv)` and shortest push.

pub mod collect;
pub mod extract;
pub mod stats;
pub mod triplets;
