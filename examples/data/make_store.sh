#!/usr/bin/env bash
# Makes a coordinator store holding trained models, the STORE that `evaluate --store` and
# `coordinator transfer --store` read in docs/transfer-quality.md: each model is published the
# way a site publishes it (its own key, a signed bundle, the coordinator's checks), through a
# coordinator served on 127.0.0.1 for the duration of the script.
#
#   examples/data/make_store.sh STORE MODEL_DIR...
#
# STORE must not exist yet. Each MODEL_DIR is a `site_trainer train --out` directory; its
# style's site is named after the style. The programs come from SB_BIN (default: build/ of this
# repository, as .ci/build makes it). Keys go to STORE/../STORE-keys/.
set -euo pipefail

usage="usage: make_store.sh STORE MODEL_DIR..."
[ $# -ge 2 ] || { echo "$usage" >&2; exit 2; }
store=$1
shift
[ ! -e "$store" ] || { echo "make_store: $store exists; give a new directory" >&2; exit 1; }
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=${SB_BIN:-$root/build}
coordinator=$bin/coordinator/coordinator
site_trainer=$bin/site_trainer/site_trainer
for program in "$coordinator" "$site_trainer"; do
    [ -x "$program" ] || { echo "make_store: no $program (run .ci/build, or set SB_BIN)" >&2; exit 1; }
done
keys="$store-keys"

"$coordinator" init --store "$store" >/dev/null
styles=()
for model in "$@"; do
    style=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["style"])' \
        "$model/manifest.json")
    [ -n "$style" ] || { echo "make_store: $model/manifest.json names no style" >&2; exit 1; }
    styles+=("$style")
    "$site_trainer" keygen --out "$keys/$style" >/dev/null
    "$coordinator" sites add --store "$store" --name "$style" --pub "$keys/$style/site.pub" \
        --role site >/dev/null
done

"$coordinator" serve --store "$store" --bind "tcp://127.0.0.1:0" >"$store-serve.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null; wait "$server" 2>/dev/null || true' EXIT
for _ in $(seq 600); do
    [ -s "$store/serve.endpoint" ] && break
    kill -0 "$server" 2>/dev/null || { cat "$store-serve.log" >&2; exit 1; }
    sleep 0.1
done
[ -s "$store/serve.endpoint" ] || { echo "make_store: the coordinator did not start" >&2; exit 1; }
endpoint=$(cat "$store/serve.endpoint")

i=0
for model in "$@"; do
    "$site_trainer" publish --model "$model" --key "$keys/${styles[$i]}/site.key" \
        --coordinator "$endpoint" --coordinator-key "$store/keys/coordinator.pub" >/dev/null
    i=$((i + 1))
done
"$coordinator" models --store "$store"
