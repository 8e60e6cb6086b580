#!/usr/bin/env bash
# Device check for a machine with an NVIDIA GPU (about five minutes once the crates are
# fetched): builds sef with the cuda feature, lists the backends, runs the GPU-vs-flex
# equivalence test on CUDA, and times the map 2 cases on CUDA beside flex.
set -euo pipefail
cd "$(dirname "$0")/.."
nvidia-smi --query-gpu=name,memory.total --format=csv || true
cargo build --release --features cuda
./target/release/sef backends
SEF_GPU_BACKEND=cuda cargo test --release --features cuda gpu_backend_agrees_with_flex -- --nocapture
for backend in flex cuda; do
    ./target/release/sef bench --backend "$backend" --only "map2 z" --iterations 10 --no-reference
done
