#!/usr/bin/env bash
# A look at the synthetic styles: one clip per style (same seed, so the same kind of route),
# a stick-figure strip per style and of all styles, their root paths, and their statistics.
# usage: examples/synth_motion/style_gallery.sh OUT_DIR [BUILD_DIR]
set -euo pipefail
out=${1:?usage: style_gallery.sh OUT_DIR [BUILD_DIR]}
build=${2:-build}
synth="$build/examples/synth_motion/synth_motion"
stats="$build/examples/synth_motion/synth_stats"
render="$build/examples/render/render"
for tool in "$synth" "$stats" "$render"; do
    [ -x "$tool" ] || { echo "style_gallery: $tool is not built (run .ci/build)" >&2; exit 1; }
done
mkdir -p "$out/bvh"
styles=$("$synth" --style list | awk '{print $1}')
rows=()
for style in $styles; do
    "$synth" --out "$out/bvh" --style "$style" --clips 3 --seed 1 2>/dev/null
    # Two strides in the first seconds, every 4th frame.
    "$render" strip --out "$out/strip_$style.png" --motion "$out/bvh/${style}_000.bvh" \
        --label "$style" --frames 30,34,38,42,46,50,54,58,62,66 --title "$style" >/dev/null
    rows+=(--motion "$out/bvh/${style}_000.bvh" --label "$style")
done
"$render" strip --out "$out/strip_all.png" "${rows[@]}" --frames 30,36,42,48,54,60,66,72 \
    --title "seed 1, clip 0 of each style" >/dev/null
"$render" paths --out "$out/paths_all.png" "${rows[@]}" --title "root paths, seed 1, clip 0" >/dev/null
"$stats" --data "$out/bvh" > "$out/stats.txt"
cat "$out/stats.txt"
echo "pictures in $out: strip_all.png, paths_all.png, strip_<style>.png" >&2
