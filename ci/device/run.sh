#!/usr/bin/env bash
# Runs on the GPU machine, from the repository root, after ci/device/prepare.sh here:
# unpacks the Vulkan loader, points the loader at the NVIDIA driver if needed, and runs
#   1. `caustics info` (device, features, trace backends),
#   2. the compute-BVH and RT-pipeline backends' test suites against the CPU oracle,
#      validation on,
#   3. compute-BVH and RT-pipeline throughput on 4M caustic-style rays (GPU timestamps),
#   4. one CPU reference render, for the machine's CPU time,
# then prints a short table. Everything also lands in $OUT for the caller.
set -uo pipefail
out=${OUT:-/tmp/out}
mkdir -p "$out"
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
# The validation layer goes beside, not into /, and is found through the loader's paths.
dpkg -x .device/vulkan-validationlayers_*.deb /tmp/vvl
export VK_ADD_LAYER_PATH=/tmp/vvl/usr/share/vulkan/explicit_layer.d
export LD_LIBRARY_PATH=/tmp/vvl/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
if ! .device/caustics info 2>&1 | grep -q "chosen"; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
fi
gpu=$(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null | head -1)
.device/caustics info --validate > "$out/info.txt" 2>&1
sed -n '/^vulkan:/,$p' "$out/info.txt"
.device/compute_bvh_tests --test-threads 1 > "$out/compute_bvh_tests.txt" 2>&1
suite=$(grep -E '^test result' "$out/compute_bvh_tests.txt" | tail -1)
CB_THROUGHPUT_RAYS=4194304 .device/compute_bvh_tests throughput --nocapture > "$out/throughput.txt" 2>&1
grep -E 'Mrays/s' "$out/throughput.txt"
.device/rt_pipeline_tests --test-threads 1 > "$out/rt_pipeline_tests.txt" 2>&1
rtp_suite=$(grep -E '^test result' "$out/rt_pipeline_tests.txt" | tail -1)
RTP_THROUGHPUT_RAYS=4194304 .device/rt_pipeline_tests throughput --nocapture > "$out/rtp_throughput.txt" 2>&1
grep -E 'Mrays/s' "$out/rtp_throughput.txt"
root=$PWD
TIMEFORMAT=%R
render_s=$( { time (cd "$out" && "$root/.device/caustics" render --camera below --out below.png --exr below.exr > render.txt 2>&1); } 2>&1 )
echo
echo "| what | result |"
echo "|---|---|"
echo "| GPU | $gpu |"
echo "| chosen Vulkan device | $(grep -m1 'chosen:' "$out/info.txt" | sed 's/^ *chosen: //') |"
echo "| trace backends | $(grep -m1 'trace backends:' "$out/info.txt" | sed 's/^ *trace backends: //') |"
echo "| validation | $(grep -m1 'validation:' "$out/info.txt" | sed 's/^ *validation: //') |"
echo "| compute-bvh suite vs CPU oracle | ${suite:-did not run} |"
grep -E 'Mrays/s' "$out/throughput.txt" | while read -r line; do echo "| compute-bvh ${line%%:*} | ${line#*: } |"; done
echo "| rt-pipeline suite vs CPU oracle | ${rtp_suite:-did not run} |"
grep -E 'Mrays/s' "$out/rtp_throughput.txt" | while read -r line; do echo "| rt-pipeline ${line%%:*} | ${line#*: } |"; done
echo "| CPU reference render, below, $(nproc) cores | ${render_s} s |"
