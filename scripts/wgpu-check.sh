#!/usr/bin/env bash
# The wgpu backend checked for real without a GPU: Mesa's software Vulkan driver (lavapipe)
# runs the GPU-vs-flex equivalence test. Installs the driver with apt (Debian), builds with
# the wgpu feature (a second full build of Burn's GPU stack: about ten minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v vulkaninfo >/dev/null; then
    apt-get update -qq && apt-get install -y -qq mesa-vulkan-drivers vulkan-tools
fi
vulkaninfo --summary 2>/dev/null | grep -E "deviceName|driverName" || true
cargo build --release --features wgpu
./target/release/sef backends
cargo test --release --features wgpu gpu_backend_agrees_with_flex -- --nocapture
