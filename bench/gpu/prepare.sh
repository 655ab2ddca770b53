#!/usr/bin/env bash
# Prepares the GPU timing of issue 16 for a device machine (one H100 or H200 lent to a session,
# see BENCHMARKS.md "GPU backend"): run here, on the development machine. It builds the release
# binary with the GPU backend and fetches the Vulkan loader the device image lacks, into
# target/gpu-carry (ignored), which `run` then carries:
#
#     bash bench/gpu/prepare.sh
#     device run, carry ["target/gpu-carry"], timeout_s 540:  bash bench/gpu/run.sh
#
# The device machine has no Rust toolchain and no package registry, so nothing is built there.
set -euo pipefail
cd "$(dirname "$0")/../.."
carry=target/gpu-carry
cargo build --release --workspace --features "ballast-render/gpu ballast-dataset/gpu" --bins
mkdir -p "$carry"
cp target/release/ballast-synth "$carry/"
strip "$carry/ballast-synth" 2>/dev/null || true
# The loader only: the NVIDIA driver brings its own ICD (run.sh points VK_DRIVER_FILES at it).
lists=/tmp/gpu-carry-apt
mkdir -p "$lists/partial"
o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
apt-get "${o[@]}" update -qq
(cd "$carry" && rm -f ./*.deb && apt-get "${o[@]}" download libvulkan1)
ls -la "$carry"
du -sh "$carry"
