//! One module per subcommand; each has an `Args` (clap) and a `run`.

pub mod realism;
pub mod render;
pub mod run;
pub mod scenes;
pub mod vision;
