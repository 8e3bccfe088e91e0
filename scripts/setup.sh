#!/usr/bin/env bash
# Idempotent machine set-up for sandservo on Debian 12 (run as root).
#
# Installs the Debian packages the build and the tests need, only when one is
# missing (so a warm machine makes no apt call at all), and checks the Rust
# toolchain. Sourced by scripts/experiment.sh and .ci/run.
set -euo pipefail

# opencv-rust generates its bindings with libclang against the system OpenCV 4.6;
# wgpu renders off-screen through Vulkan, on Mesa's lavapipe when there is no GPU.
# plotters draws the reports' text with system fonts (fontconfig, FreeType, DejaVu); the
# report test opens the pages in headless Chromium. The arm build's tests run the controller
# over a real ROS1 master (Debian's rosmaster) against the simulator behind the driver's topics.
# The sweep tests submit array jobs to a private single-node Slurm (slurm-wlm, munge;
# scripts/slurm-local.sh starts it).
SANDSERVO_DEBIAN_PACKAGES=(libopencv-dev clang libclang-dev mesa-vulkan-drivers libvulkan1 pkg-config
  libfontconfig1-dev libfreetype-dev fonts-dejavu-core chromium python3-rosmaster slurm-wlm munge)

missing=()
for pkg in "${SANDSERVO_DEBIAN_PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "setup: installing missing Debian packages: ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: need root to apt-get install ${missing[*]}" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

for tool in cargo rustc; do
  command -v "$tool" >/dev/null 2>&1 || { echo "setup: $tool not found (install Rust 1.95 with rustup)" >&2; exit 1; }
done
cargo fmt --version >/dev/null 2>&1 || { echo "setup: rustfmt missing (rustup component add rustfmt)" >&2; exit 1; }
cargo clippy --version >/dev/null 2>&1 || { echo "setup: clippy missing (rustup component add clippy)" >&2; exit 1; }

# Mesa's Vulkan loader probes for a Wayland session and complains when there is none; a
# private runtime dir keeps headless runs quiet.
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR=/tmp/sandservo-runtime-$(id -u)
  mkdir -p -m 700 "$XDG_RUNTIME_DIR"
fi

# One persistent target directory outside the clone, so that CI and the main
# job share one build and a warm run only rebuilds the workspace crates.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/sandservo/target}"
mkdir -p "$CARGO_TARGET_DIR"
