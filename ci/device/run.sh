#!/usr/bin/env bash
# Runs on the GPU machine, from the repository root, after ci/device/prepare.sh here:
# unpacks the Vulkan loader, points the loader at the NVIDIA driver if needed, and runs
#   1. `caustics info` (device, features, trace backends),
#   2. the compute-BVH and RT-pipeline backends' test suites against the CPU oracle, and the
#      graphics-pipeline and caustics-map suites, validation on,
#   3. compute-BVH and RT-pipeline throughput on 4M caustic-style rays (GPU timestamps),
#   4. one CPU reference render, for the machine's CPU time, and the GPU frame of the default
#      scene at 1920x1080 with its 2048^2 map (first-frame per-pass timestamps and its PNG),
#   5. `caustics bench --trace` of rt-pipeline and compute-bvh at the default sizes (10k, 100k
#      and 1M triangles; 64^2 to 2048^2 rays; GPU timestamps), and of the CPU backend on the
#      16 cores up to 1024^2 rays (well under a minute together; a backend that cannot be
#      made is reported with its reason and the rest still run),
#   6. `caustics bench`: the GPU frame at its defaults (default scene, 1920x1080, 2048^2 map,
#      10 warm-up and 100 timed frames at 1/60 s steps; per-pass median and p95 from GPU
#      timestamps), then traced by compute-bvh (20 frames), with every pixel gathered
#      (`--gather-resolution full`, 20 frames) and from below (30 frames with
#      the hulls, 30 with `--underwater-beams gather`, then 30 with the hulls and `[render]
#      bounce` on, as the seed's views from below),
# in the order 1, 5, 6, 2, 3, 4 (the benchmarks first, so a run cut short keeps them), each
# step under a timeout, then prints a short table. Everything also lands in $OUT for the caller (8 files, the most
# that come back).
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
# QUICK=1, for a call with little device time left (about 300 s): the trace backends at
# three ray counts (3 runs each), then the GPU frame (30 frames, 20 traced by compute-bvh,
# and 10 with every pixel gathered; from below 20 with the hulls, 20 gathered, and 20 with
# bounce on), their own tables only; with `.device/caustics_before` the same frame above and
# below by that build; then the default frame at 1920x1080 as a PNG, and stop.
# QUICK=2, for the least device time (about 150 s): the trace backends on 100k triangles at
# 1024^2 and 2048^2 rays (3 runs each), then the GPU frame above, below with the hulls and
# below gathered, 10 frames each.
# QUICK=3, a before/after and scaling call (about 300 s): `caustics info` measuring `auto`
# afresh (CAUSTICS_AUTO_TUNE=refresh); the default frame above and below by
# `.device/caustics_before` (an earlier build, copied there by hand) and by this build, at
# their defaults (auto), with every pixel gathered, and below with each beam path and trace
# backend; bounce on, with
# each beam path; then the scaling of the frame above (auto) against the caustics-map side
# (256 to 4096), the image size (720p to 4K) and the scene's triangles (the sand ridge's
# grid, 12k to 1M in all), 10 frames each, with each series' fitted exponent (the slope of
# log total against log size) in the table at the end.
total_of() { awk -F' *[|] *' '/^[|] [*][*]total[*][*] [|]/ {print $3; exit}'; }
fit() { # "x y" lines -> least-squares slope of log y on log x
    awk '$2 > 0 {lx = log($1); ly = log($2); n++; sx += lx; sy += ly; sxx += lx*lx; sxy += lx*ly}
        END {if (n > 1) printf "%.2f", (n*sxy - sx*sy) / (n*sxx - sx*sx); else print "-"}'
}
# The suites read the repository's files where it was built: point that path here.
if [ -f .device/build_root ] && [ ! -e "$(cat .device/build_root)" ]; then
    mkdir -p "$(dirname "$(cat .device/build_root)")" && ln -s "$PWD" "$(cat .device/build_root)"
fi
if [ "${QUICK:-0}" = 3 ]; then
    echo "== GPU: $gpu"
    # The gathers' suites when prepare.sh packed them (SUITES), validation on.
    suite_rows=()
    for t in caustics_gather volumetric; do
        [ -x ".device/${t}_tests" ] || continue
        res=$(timeout 150 ".device/${t}_tests" 2>&1; echo "exit status $?")
        { echo "== $t"; echo "$res"; } >> "$out/suites.txt"
        echo "$res" | grep -E "^test |test result|panicked|^exit status"
        suite_rows+=("| $t tests (validation on) | $(echo "$res" | grep -m1 '^test result') $(echo "$res" | tail -1) | |")
    done
    CAUSTICS_AUTO_TUNE=refresh timeout 120 .device/caustics info > "$out/info_auto.txt" 2>&1
    sed -n '/auto (caustics_frame/,/--trace auto (the frame)/p' "$out/info_auto.txt"
    rows=()
    row() { # label, then the bench command's arguments
        local label=$1; shift
        local res
        res=$(timeout 90 "$@" 2>&1)
        echo "== $label"; echo "$res"
        echo "$res" >> "$out/bench_all.txt"
        rows+=("| $label | $(echo "$res" | total_of) | $(echo "$res" | grep -m1 '^Host:' | sed 's/^Host: //') |")
    }
    sed 's/^bounce = false/bounce = true/' crates/caustics-core/src/scene/default.toml > /tmp/bounce.toml
    if [ -x .device/caustics_before ]; then
        row "before: above, auto" .device/caustics_before bench --frames 20 --warmup 3
        row "before: below, auto" .device/caustics_before bench --camera below --frames 10 --warmup 2
    fi
    row "after: above, auto" .device/caustics bench --frames 20 --warmup 3 --json "$out/bench_frame.json"
    row "after: below, auto" .device/caustics bench --camera below --frames 20 --warmup 3 --json "$out/bench_frame_below.json"
    row "after: above, --gather-resolution full" .device/caustics bench --gather-resolution full --frames 20 --warmup 3
    row "after: below, --gather-resolution full" .device/caustics bench --camera below --gather-resolution full --frames 10 --warmup 2
    row "after: above, map raster" .device/caustics bench --caustics-map-method raster --frames 20 --warmup 3
    row "after: above, map traced" .device/caustics bench --caustics-map-method traced --frames 20 --warmup 3
    row "after: above, map traced, compute-bvh" .device/caustics bench --caustics-map-method traced --tracer compute-bvh --frames 20 --warmup 3
    row "after: below, gather, compute-bvh" .device/caustics bench --camera below --underwater-beams gather --tracer compute-bvh --frames 10 --warmup 2
    row "after: below, gather, rt-pipeline" .device/caustics bench --camera below --underwater-beams gather --tracer rt-pipeline --frames 10 --warmup 2
    row "after: below, hulls, compute-bvh" .device/caustics bench --camera below --underwater-beams hulls --tracer compute-bvh --frames 5 --warmup 1
    row "after: below, bounce on, auto (hulls)" .device/caustics bench --scene /tmp/bounce.toml --camera below --frames 5 --warmup 1
    row "after: below, bounce on, gather" .device/caustics bench --scene /tmp/bounce.toml --camera below --underwater-beams gather --frames 10 --warmup 2
    : > /tmp/fit_map; : > /tmp/fit_size; : > /tmp/fit_tris
    for m in 256 512 1024 2048 4096; do
        row "scaling: map $m^2" .device/caustics bench --caustics-map "$m" --frames 10 --warmup 2
        echo "$m $(echo "${rows[-1]}" | awk -F' *[|] *' '{print $3}')" >> /tmp/fit_map
    done
    for wh in 1280x720 1920x1080 2560x1440 3840x2160; do
        row "scaling: image $wh" .device/caustics bench --width "${wh%x*}" --height "${wh#*x}" --frames 10 --warmup 2
        echo "$(( ${wh%x*} * ${wh#*x} )) $(echo "${rows[-1]}" | awk -F' *[|] *' '{print $3}')" >> /tmp/fit_size
    done
    for r in 72 123 225 400 708; do
        sed "s/^resolution = 24$/resolution = $r/" crates/caustics-core/src/scene/default.toml > /tmp/tris.toml
        tris=$(( 2752 - 1058 + 2 * (r - 1) * (r - 1) ))
        row "scaling: $tris triangles (ridge $r^2)" .device/caustics bench --scene /tmp/tris.toml --frames 10 --warmup 2
        echo "$tris $(echo "${rows[-1]}" | awk -F' *[|] *' '{print $3}')" >> /tmp/fit_tris
    done
    (cd /tmp && timeout 60 "$OLDPWD/.device/caustics" render --camera below --width 1920 --height 1080 \
        --out "$out/gpu_below.png" > /tmp/render_below.txt 2>&1; tail -2 /tmp/render_below.txt)
    echo
    echo "| run (1920x1080, map 2048^2 unless named) | GPU total median ms | host |"
    echo "|---|---|---|"
    [ ${#suite_rows[@]} -gt 0 ] && printf '%s\n' "${suite_rows[@]}"
    printf '%s\n' "${rows[@]}"
    echo "| fitted exponent: total vs map side | $(fit < /tmp/fit_map) | |"
    echo "| fitted exponent: total vs image pixels | $(fit < /tmp/fit_size) | |"
    echo "| fitted exponent: total vs scene triangles | $(fit < /tmp/fit_tris) | |"
    exit 0
fi
if [ "${QUICK:-0}" = 2 ]; then
    echo "== GPU: $gpu"
    timeout 60 .device/caustics bench --trace --backends rt-pipeline,compute-bvh --rays 1024,2048 \
        --triangles 100k --repeat 3 --json "$out/bench_trace.json" 2>&1
    timeout 50 .device/caustics bench --frames 10 --warmup 3 --json "$out/bench_frame.json" 2>&1
    timeout 40 .device/caustics bench --camera below --frames 10 --warmup 2 2>&1
    timeout 40 .device/caustics bench --camera below --underwater-beams gather --frames 10 --warmup 2 2>&1
    exit 0
fi
if [ "${QUICK:-0}" = 1 ]; then
    echo "== GPU: $gpu"
    timeout 100 .device/caustics bench --trace --backends rt-pipeline,compute-bvh --rays 256,1024,2048 \
        --repeat 3 --json "$out/bench_trace.json" 2>&1
    timeout 100 .device/caustics bench --frames 30 --warmup 5 --json "$out/bench_frame.json" 2>&1
    timeout 60 .device/caustics bench --tracer compute-bvh --frames 20 --warmup 3 2>&1
    timeout 60 .device/caustics bench --gather-resolution full --frames 10 --warmup 3 2>&1
    timeout 60 .device/caustics bench --camera below --frames 20 --warmup 3 --json "$out/bench_frame_below.json" 2>&1
    timeout 60 .device/caustics bench --camera below --underwater-beams gather --frames 20 --warmup 3 2>&1
    sed 's/^bounce = false/bounce = true/' crates/caustics-core/src/scene/default.toml > /tmp/bounce.toml
    timeout 60 .device/caustics bench --scene /tmp/bounce.toml --camera below --frames 20 --warmup 3 2>&1
    # An earlier build beside this one (`.device/caustics_before`, copied there by hand):
    # the same default frame above and below, for a before/after table from one call.
    if [ -x .device/caustics_before ]; then
        echo "== before: .device/caustics_before"
        timeout 60 .device/caustics_before bench --frames 30 --warmup 5 2>&1
        timeout 60 .device/caustics_before bench --camera below --frames 20 --warmup 3 2>&1
    fi
    (cd /tmp && timeout 60 "$OLDPWD/.device/caustics" render --width 1920 --height 1080 --out "$out/gpu_frame.png" \
        --exr /tmp/gpu_frame.exr > /tmp/render_gpu.txt 2>&1; tail -3 /tmp/render_gpu.txt)
    exit 0
fi
# Trace-backend throughput; the tables go to the terminal, the rows to the final table.
bench_start=$SECONDS
bench_gpu=$(timeout 150 .device/caustics bench --trace --backends rt-pipeline,compute-bvh --json "$out/bench_trace.json" 2>&1)
echo "$bench_gpu"
bench_cpu=$(timeout 60 .device/caustics bench --trace --backends cpu --rays 64,256,1024 --json /tmp/bench_trace_cpu.json 2>&1)
echo "$bench_cpu"
bench_s=$((SECONDS - bench_start))
# The GPU frame, pass by pass (its table to the terminal, its rows to the final table).
frame_start=$SECONDS
bench_frame=$(timeout 240 .device/caustics bench --json "$out/bench_frame.json" 2>&1)
echo "$bench_frame"
# The same frame traced by compute-bvh (fewer frames: it is the fallback, not the default).
bench_frame_cb=$(timeout 90 .device/caustics bench --tracer compute-bvh --frames 20 --warmup 3 2>&1)
echo "$bench_frame_cb"
# The camera in the water: the hulls, the mirror gather and Snell's window.
bench_frame_full=$(timeout 90 .device/caustics bench --gather-resolution full --frames 20 --warmup 3 2>&1)
echo "$bench_frame_full"
bench_frame_below=$(timeout 90 .device/caustics bench --camera below --frames 30 --warmup 5 --json /tmp/bench_frame_below.json 2>&1)
echo "$bench_frame_below"
# The same view with its volumetrics gathered in compute shaders instead of the hulls.
bench_frame_gather=$(timeout 90 .device/caustics bench --camera below --underwater-beams gather --frames 30 --warmup 5 --json /tmp/bench_frame_gather.json 2>&1)
echo "$bench_frame_gather"
# The seed's views from below render a secondary volumetric bounce: the default scene with
# `[render] bounce` on (the one-bounce map and the one-bounce beams).
sed 's/^bounce = false/bounce = true/' crates/caustics-core/src/scene/default.toml > /tmp/bounce.toml
bench_frame_bounce=$(timeout 90 .device/caustics bench --scene /tmp/bounce.toml --camera below --frames 30 --warmup 5 --json /tmp/bench_frame_bounce.json 2>&1)
echo "$bench_frame_bounce"
frame_s=$((SECONDS - frame_start))
# The slower checks come after the benchmarks, so that a run cut short still has those.
# The oracle suites and throughputs of both trace backends, and the graphics-pipeline and
# caustics-map suites of the raster passes, into two files (8 files come back at most).
suites="$out/suites.txt"; : > "$suites"
for t in compute_bvh rt_pipeline tracer workloads graphics caustics_map; do
    echo "== $t" >> "$suites"
    timeout 60 .device/${t}_tests --test-threads 1 >> "$suites" 2>&1
done
suite_result() { awk -v t="$1" '$0 == "== " t {on=1; next} /^== / {on=0} on && /^test result/ {r=$0} END {print r}' "$suites"; }
CB_THROUGHPUT_RAYS=4194304 timeout 60 .device/compute_bvh_tests throughput --nocapture > "$out/throughput.txt" 2>&1
RTP_THROUGHPUT_RAYS=4194304 timeout 60 .device/rt_pipeline_tests throughput --nocapture > /tmp/rtp_throughput.txt 2>&1
grep -E 'Mrays/s' "$out/throughput.txt" /tmp/rtp_throughput.txt
cat /tmp/rtp_throughput.txt >> "$out/throughput.txt"
root=$PWD
TIMEFORMAT=%R
mkdir -p /tmp/render
render_s=$( { time (cd /tmp/render && timeout 90 "$root/.device/caustics" render --backend reference --camera below --out below.png --exr below.exr > "$out/render.txt" 2>&1); } 2>&1 )
# The GPU frame of the default scene at 1920x1080 with its 2048^2 caustics map, from above
# with both trace backends (per-pass GPU timestamps), the last one validated, and its PNG.
for tr in rt-pipeline; do
    echo "== render --backend gpu --trace $tr --width 1920 --height 1080" >> "$out/render.txt"
    (cd /tmp/render && timeout 120 "$root/.device/caustics" render --backend gpu --trace "$tr" --width 1920 --height 1080 \
        --out "gpu_$tr.png" --exr "gpu_$tr.exr" > "/tmp/render/gpu_$tr.txt" 2>&1)
    cat "/tmp/render/gpu_$tr.txt" >> "$out/render.txt"
done
(cd /tmp/render && timeout 120 "$root/.device/caustics" render --backend gpu --validate --width 480 --height 270 \
    --out gpu_validate.png --exr gpu_validate.exr > /tmp/render/gpu_validate.txt 2>&1)
cat /tmp/render/gpu_validate.txt >> "$out/render.txt"
cp /tmp/render/gpu_rt-pipeline.png "$out/gpu_frame.png" 2>/dev/null
# One final-table row per bench row ("| backend | clock | triangles | rays | median ms | p95 ms
# | Mrays/s | same hits as CPU oracle |") and per backend that could not run.
bench_rows() {
    awk -F' *[|] *' '
        /^[|] (rt-pipeline|ray-query|compute-bvh|cpu) [|]/ {
            printf "| bench --trace %s, %s triangles, %s rays, %s | %s ms median, %s Mrays/s, oracle %s |\n", $2, $4, $5, $3, $6, $8, $9
        }
        /^(rt-pipeline|ray-query|compute-bvh|cpu): (not available|failed)/ {
            name = $0; sub(/: .*/, "", name); why = $0; sub(/^[^:]*: /, "", why)
            printf "| bench --trace %s | %s |\n", name, why
        }'
}
echo
echo "| what | result |"
echo "|---|---|"
echo "| GPU | $gpu |"
echo "| chosen Vulkan device | $(grep -m1 'chosen:' "$out/info.txt" | sed 's/^ *chosen: //') |"
echo "| usable trace backends | $(grep -m1 'usable trace backends:' "$out/info.txt" | sed 's/^ *usable trace backends: //') |"
echo "| --trace auto | $(grep -m1 -- '--trace auto:' "$out/info.txt" | sed 's/^ *--trace auto: //') |"
echo "| validation | $(grep -m1 'validation:' "$out/info.txt" | sed 's/^ *validation: //') |"
for t in compute_bvh rt_pipeline tracer workloads graphics caustics_map; do echo "| $t tests (validation on) | $(suite_result $t) |"; done
grep -E 'Mrays/s' "$out/throughput.txt" | while read -r line; do echo "| compute-bvh ${line%%:*} | ${line#*: } |"; done
grep -E 'Mrays/s' /tmp/rtp_throughput.txt | while read -r line; do echo "| rt-pipeline ${line%%:*} | ${line#*: } |"; done
echo "| CPU reference render, below, $(nproc) cores | ${render_s} s |"
for tr in rt-pipeline; do
    echo "| GPU frame 1920x1080, map 2048^2, --trace $tr | $(grep -m1 -E '^rendered|^error' "/tmp/render/gpu_$tr.txt") |"
    awk -v tr="$tr" '/^  [a-z].* ms$/ {v = $(NF-1); n = $0; sub(/ +[0-9.]+ ms$/, "", n); sub(/^ +/, "", n)
        printf "| ... %s: %s | %s ms |\n", tr, n, v}' "/tmp/render/gpu_$tr.txt"
done
echo "| GPU frame 480x270 --validate | $(tail -1 /tmp/render/gpu_validate.txt) |"
echo "$bench_gpu" | bench_rows
echo "$bench_cpu" | bench_rows
echo "| bench --trace, both runs, wall time | ${bench_s} s |"
echo "$bench_frame" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] / {printf "| bench (GPU frame 1920x1080, map 2048^2): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench (GPU frame) | %s |\n", $0}'
echo "$bench_frame_cb" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] / {printf "| bench --tracer compute-bvh (GPU frame, 20 frames): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench --tracer compute-bvh (GPU frame) | %s |\n", $0}'
echo "$bench_frame_full" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] (beams|[*][*]total[*][*]) / {printf "| bench --gather-resolution full (GPU frame, 20 frames): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench --gather-resolution full | %s |\n", $0}'
echo "$bench_frame_below" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] / {printf "| bench --camera below (GPU frame, 30 frames): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench --camera below (GPU frame) | %s |\n", $0}'
echo "$bench_frame_gather" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] / {printf "| bench --camera below --underwater-beams gather (30 frames): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench --camera below --underwater-beams gather | %s |\n", $0}'
echo "$bench_frame_bounce" | awk -F' *[|] *' '
    /^[|] pass [|]/ || /^[|]---/ {next}
    /^[|] / {printf "| bench --camera below, bounce on (30 frames): %s | median %s ms, p95 %s ms |\n", $2, $3, $4}
    /^error/ {printf "| bench --camera below, bounce on | %s |\n", $0}'
echo "| bench (GPU frame) $(echo "$bench_frame" | grep -m1 '^Settings:') wall time | ${frame_s} s |"
