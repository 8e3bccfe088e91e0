#!/usr/bin/env bash
# The README's first command: set up the machine, build, and run the main job.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
cargo build --release --locked --bin sandservo
bin="$CARGO_TARGET_DIR/release/sandservo"
"$bin" --help
echo
"$bin" scenes
