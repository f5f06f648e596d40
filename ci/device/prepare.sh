#!/usr/bin/env bash
# Prepares a measurement on the GPU machine (no Rust toolchain there): builds the release
# binaries here, strips them, and gathers them with the amd64 Vulkan loader and validation
# layer packages into .device/ and .gl/ (both ignored by git; the device tool carries them).
# Then run, in one device call: `ci/device/run.sh` with carry [".gl", ".device"].
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
# Through git, since in a worktree .git is a file and the exclude list lives in the common dir.
exclude=$(git rev-parse --git-path info/exclude)
mkdir -p "$(dirname "$exclude")"
for d in .gl .device; do grep -qx "/$d/" "$exclude" 2>/dev/null || echo "/$d/" >> "$exclude"; done
mkdir -p .gl .device /tmp/amd64/partial
apt_amd64=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64)
if ! ls .gl/libvulkan1_*.deb >/dev/null 2>&1; then
    apt-get "${apt_amd64[@]}" update >/dev/null
    (cd .gl && apt-get "${apt_amd64[@]}" download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
fi
if ! ls .device/vulkan-validationlayers_*.deb >/dev/null 2>&1; then
    apt-get "${apt_amd64[@]}" update >/dev/null
    (cd .device && apt-get "${apt_amd64[@]}" download vulkan-validationlayers)
fi
cargo build --release -p caustics-app
cp target/release/caustics .device/caustics
# The suites that run there: the trace backends' oracle suites, compute-bvh and rt-pipeline
# (the H100 has ray-tracing pipelines but no ray queries), and the graphics-pipeline and
# caustics-map suites of the raster passes. SUITES="crate:test ..." picks others (the carry
# holds 64 MiB: two caustics builds and a few suites), e.g. the gathers' for QUICK=3:
# SUITES="caustics-raster:caustics_gather caustics-frame:volumetric".
suites=${SUITES:-caustics-trace:compute_bvh caustics-trace:rt_pipeline caustics-trace:tracer caustics-trace:workloads caustics-gpu:graphics caustics-raster:caustics_map}
rm -f .device/*_tests
# Where the suites look for the repository's files (their CARGO_MANIFEST_DIR): run.sh links
# it to its own copy.
git rev-parse --show-toplevel > .device/build_root
for pt in $suites; do
    p=${pt%%:*} t=${pt#*:}
    test_bin=$(cargo test --release -p "$p" --test "$t" --no-run --message-format=json 2>/dev/null \
        | grep -o "\"executable\":\"[^\"]*$t[^\"]*\"" | tail -1 | cut -d'"' -f4)
    cp "$test_bin" ".device/${t}_tests"
done
strip .device/caustics .device/*_tests
ls -la .gl .device
