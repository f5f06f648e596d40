#!/usr/bin/env bash
# Renders the README's gallery: every camera preset of the built-in scene (`caustics render
# --camera all`, each with the `[render]` settings its preset sets) at the default 480x270
# into docs/gallery/caustics_<preset>.png, the EXRs beside them in a temporary folder. Run it
# after a change to a pass or to the built-in scene, look at the images, and commit them.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
exr_dir=$(mktemp -d)
trap 'rm -rf "$exr_dir"' EXIT
cargo run --release -p caustics-app -- render --camera all \
    --out docs/gallery/caustics.png --exr "$exr_dir/caustics.exr"
ls -l docs/gallery
