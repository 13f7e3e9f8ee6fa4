#!/usr/bin/env bash
# StyleBridge end to end on one machine: a public base model, three clinics' private adapters of
# it, one coordinator, one client.
#
#   examples/quickstart.sh [--quick] [--out DIR] [--no-build] [--build-dir DIR]
#
# 1. installs what is missing and builds (unless --no-build);
# 2. generates public walking data of three styles and private walking data for three clinics,
#    one style each (synthetic, examples/synth_motion), each clinic in its own directory that the
#    coordinator process is never given;
# 3. a consortium pretrains a base model on the public data (site_trainer pretrain);
# 4. each clinic makes its keys and trains a small adapter of the base on its data with DP-SGD
#    (epsilon 10 per recording file); only the adapter and the base's digest are published;
# 5. starts a coordinator on 127.0.0.1 on a free port that requires DP of every bundle (but bases
#    from the consortium), registers the consortium, the clinics and one client;
# 6. the consortium publishes the base, each clinic its signed adapter bundle;
# 7. the client transfers a held-out motion between styles, vanilla and KMCG, through the coordinator;
# 8. an evaluator runs the evaluation harness on held-out data against the coordinator's models;
# 9. renders the transfers to PNG strips and to web pages that play them (render html), stops
#    the coordinator, prints the audit report (each adapter's base and epsilon, what else each
#    peer sent) and writes the auditor's page (render audit).
#
# --quick is the shortened pipeline the test suite runs (fewer clips and steps; same steps otherwise).
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out="$root/out/quickstart"
build="$root/build"
do_build=1
quick=0

usage() { sed -n '2,23p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
    case "$1" in
        --quick) quick=1 ;;
        --out) out="$2"; shift ;;
        --no-build) do_build=0 ;;
        --build-dir) build="$2"; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "quickstart: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
    shift
done

build=$(realpath -m "$build")  # .ci/build runs from the repository root

# ---- sizes: the full run takes a few minutes on 2 cores; --quick is for CI ---------------------
if [ "$quick" -eq 1 ]; then
    clips=4; public_clips=4; base_steps=80; adapter_steps=8
    eval_files=1; eval_sources=2; eval_references=4; ddim_steps=10
else
    clips=12; public_clips=12; base_steps=1500; adapter_steps=100
    eval_files=10; eval_sources=16; eval_references=32; ddim_steps=50
fi
clinic_names=(riverside hillcrest lakeside)
clinic_styles=(neutral sneaky happy)
public_styles=(proud tired stiff)
consortium=consortium
base_name=synthetic-base
client=physio-app

# ---- every process we start is stopped on exit, also on failure or Ctrl-C ---------------------
pids=()
cleanup() {
    local status=$?
    for pid in "${pids[@]}"; do
        if kill -0 "$pid" 2>/dev/null; then
            kill -TERM "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -KILL "$pid" 2>/dev/null || true
        fi
        wait "$pid" 2>/dev/null || true
    done
    if [ "$status" -ne 0 ]; then
        echo "quickstart: FAILED (exit $status); logs are in $out/logs" >&2
    fi
    exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

step() { printf '\n==> %s\n' "$*"; }
t0=$(date +%s)

# ---- 1. install and build ----------------------------------------------------------------------
if [ "$do_build" -eq 1 ]; then
    step "installing what is missing and building (Release) in $build"
    "$root/.ci/install"
    # The configuration of .ci/build (tests on), so a later .ci/test reuses these objects.
    SB_BUILD_DIR="$build" SB_BUILD_TARGETS="site_trainer coordinator synth_motion render evaluate" \
        "$root/.ci/build"
fi
site_trainer="$build/site_trainer/site_trainer"
coordinator="$build/coordinator/coordinator"
synth_motion="$build/examples/synth_motion/synth_motion"
render="$build/examples/render/render"
evaluate="$build/examples/evaluate/evaluate"
for exe in "$site_trainer" "$coordinator" "$synth_motion" "$render" "$evaluate"; do
    [ -x "$exe" ] || { echo "quickstart: $exe is not built (run without --no-build)" >&2; exit 1; }
done

rm -rf "$out"
mkdir -p "$out/logs"
logs="$out/logs"
store="$out/coordinator/store"

# ---- 2. public data for the base, private data, one directory per clinic -------------------------
step "generating public data: ${#public_styles[@]} styles, $public_clips walks each"
for i in "${!public_styles[@]}"; do
    "$synth_motion" --out "$out/$consortium/public/${public_styles[$i]}" \
        --style "${public_styles[$i]}" --clips "$public_clips" --seed $((200 + i))
done
step "generating private data: ${#clinic_names[@]} clinics, $clips walks each"
for i in "${!clinic_names[@]}"; do
    name=${clinic_names[$i]}
    "$synth_motion" --out "$out/clinics/$name/data" --style "${clinic_styles[$i]}" \
        --clips "$clips" --seed $((100 + i))
done
# The client's own motion to restyle (not in any clinic's data), and the evaluator's held-out
# reference sets (other seeds than the clinics' training data).
"$synth_motion" --out "$out/client/motions" --style "${clinic_styles[0]}" --clips 1 --seed 9001
for style in "${clinic_styles[@]}"; do
    "$synth_motion" --out "$out/evaluation/data/$style" --style "$style" \
        --clips "$eval_files" --seed 7000
done

# ---- 3. the consortium's base model -------------------------------------------------------------
step "consortium: pretraining the base on public data (tiny preset, $base_steps steps)"
"$site_trainer" keygen --out "$out/$consortium/keys" > "$logs/$consortium-keygen.txt"
"$site_trainer" pretrain --data "$out/$consortium/public" --out "$out/$consortium/base" \
    --name "$base_name" --preset tiny --steps "$base_steps" --seed 1 --checkpoint-every 0 \
    > "$logs/$consortium-pretrain.txt" 2> "$logs/$consortium-pretrain.log" ||
    { tail -n 5 "$logs/$consortium-pretrain.log" >&2; exit 1; }
tail -n 1 "$logs/$consortium-pretrain.txt"

# ---- 4. keys and adapters at each clinic ----------------------------------------------------------
# The clinics are separate machines in real life; here they train side by side (one LibTorch
# thread each), their progress in logs/<clinic>-train.log. Each gets a copy of the public base.
for i in "${!clinic_names[@]}"; do
    name=${clinic_names[$i]}
    dir="$out/clinics/$name"
    step "clinic $name: keys and a look at its data"
    "$site_trainer" keygen --out "$dir/keys" | tee "$logs/$name-keygen.txt"
    "$site_trainer" inspect --data "$dir/data" > "$logs/$name-inspect.txt" 2>&1 ||
        { tail -n 5 "$logs/$name-inspect.txt" >&2; exit 1; }
    tail -n 1 "$logs/$name-inspect.txt"
done
step "training the clinics' adapters of the base side by side (DP-SGD, epsilon 10 per file, $adapter_steps steps each)"
train_pids=()
for i in "${!clinic_names[@]}"; do
    name=${clinic_names[$i]}
    dir="$out/clinics/$name"
    "$site_trainer" train --base "$out/$consortium/base" --data "$dir/data" \
        --style "${clinic_styles[$i]}" --out "$dir/model" --steps "$adapter_steps" --mirror \
        --batch "$clips" --dp-epsilon 10 --dp-delta 1e-3 --dp-noise-draws 2 --dp-unit-clips 1 \
        --seed $((1 + i)) --checkpoint-every 0 \
        > "$logs/$name-summary.txt" 2> "$logs/$name-train.log" &
    train_pids+=($!)
    pids+=($!)
done
while :; do
    running=0
    for pid in "${train_pids[@]}"; do kill -0 "$pid" 2>/dev/null && running=1; done
    [ "$running" -eq 1 ] || break
    sleep 10
    for name in "${clinic_names[@]}"; do
        printf '  %-10s %s\n' "$name" "$(tail -c 200 "$logs/$name-train.log" | tr '\r' '\n' | grep . | tail -n 1)"
    done
done
for i in "${!train_pids[@]}"; do
    if ! wait "${train_pids[$i]}"; then
        echo "quickstart: training at clinic ${clinic_names[$i]} failed:" >&2
        tail -n 5 "$logs/${clinic_names[$i]}-train.log" >&2
        exit 1
    fi
    tail -n 3 "$logs/${clinic_names[$i]}-summary.txt"
done
pids=()
"$site_trainer" keygen --out "$out/client/keys" > "$logs/client-keygen.txt"

# ---- 5. the coordinator ------------------------------------------------------------------------
step "coordinator: init (DP required; the consortium's base exempt), allowlist, serve on 127.0.0.1 (free port)"
"$coordinator" init --store "$store" --require-dp --max-epsilon 10 --base-sites "$consortium" |
    tee "$logs/coordinator-init.txt"
"$coordinator" sites add --store "$store" --name "$consortium" \
    --pub "$out/$consortium/keys/site.pub" --role site
for name in "${clinic_names[@]}"; do
    "$coordinator" sites add --store "$store" --name "$name" --pub "$out/clinics/$name/keys/site.pub" \
        --role site
done
"$coordinator" sites add --store "$store" --name "$client" --pub "$out/client/keys/site.pub" --role client
"$coordinator" serve --store "$store" --bind "tcp://127.0.0.1:0" --workers 2 \
    > "$logs/coordinator-serve.log" 2>&1 &
pids+=($!)
for _ in $(seq 300); do
    [ -s "$store/serve.endpoint" ] && break
    kill -0 "${pids[0]}" 2>/dev/null || { cat "$logs/coordinator-serve.log" >&2; exit 1; }
    sleep 0.1
done
[ -s "$store/serve.endpoint" ] || { echo "quickstart: coordinator did not start" >&2; exit 1; }
endpoint=$(cat "$store/serve.endpoint")
coordinator_pub="$store/keys/coordinator.pub"
echo "coordinator listening at $endpoint"

# ---- 6. the base, then each clinic's signed adapter bundle (the adapter only) ------------------
step "consortium publishes the base"
"$site_trainer" publish --model "$out/$consortium/base" --key "$out/$consortium/keys/site.key" \
    --coordinator "$endpoint" --coordinator-key "$coordinator_pub" | tee "$logs/$consortium-receipt.txt"
for name in "${clinic_names[@]}"; do
    step "clinic $name publishes its adapter"
    "$site_trainer" publish --model "$out/clinics/$name/model" --key "$out/clinics/$name/keys/site.key" \
        --coordinator "$endpoint" --coordinator-key "$coordinator_pub" | tee "$logs/$name-receipt.txt"
done
"$coordinator" models --store "$store"

# ---- 7. the client restyles its motion through the coordinator --------------------------------
source_style=${clinic_styles[0]}
motion=$(ls "$out/client/motions"/*.bvh | head -n 1)
mkdir -p "$out/client/transfers" "$out/client/reports" "$out/client/receipts"
for target in "${clinic_styles[@]:1}"; do
    for method in vanilla kmcg; do
        step "client: $source_style -> $target ($method) through the coordinator"
        name="${source_style}-to-${target}-${method}"
        # The JSON report names the keyframes KMCG pinned (the motion page marks them); the
        # receipt is the coordinator's signed word for the transfer (the auditor's page checks it).
        "$coordinator" transfer --connect "$endpoint" --key "$out/client/keys/site.key" \
            --coordinator-key "$coordinator_pub" --from "$source_style" --to "$target" \
            --motion "$motion" --out "$out/client/transfers/$name.bvh" \
            --method "$method" --steps "$ddim_steps" --receipt "$out/client/receipts/$name.json" \
            --json > "$out/client/reports/$name.json"
        echo "wrote $out/client/transfers/$name.bvh (report client/reports/$name.json, receipt client/receipts/$name.json)"
    done
done

# ---- 8. evaluation harness (held-out data, models from the coordinator's registry) ------------
step "evaluation harness: every style pair, vanilla and KMCG, and each adapter's own samples"
"$evaluate" --data "$out/evaluation/data" --store "$store" --steps "$ddim_steps" --own \
    --sources "$eval_sources" --references "$eval_references" 2> "$logs/evaluate.log" \
    | tee "$out/evaluation/metrics.txt" || { tail -n 5 "$logs/evaluate.log" >&2; exit 1; }

# ---- 9. pictures --------------------------------------------------------------------------------
step "rendering the transfers"
mkdir -p "$out/pictures"
for target in "${clinic_styles[@]:1}"; do
    base="$out/client/transfers/${source_style}-to-${target}"
    "$render" strip --out "$out/pictures/${source_style}-to-${target}.png" \
        --motion "$motion" --label "source ($source_style)" \
        --motion "$base-vanilla.bvh" --label "vanilla -> $target" \
        --motion "$base-kmcg.bvh" --label "KMCG -> $target" --count 8
    "$render" paths --out "$out/pictures/${source_style}-to-${target}-paths.png" \
        --motion "$motion" --label source --motion "$base-vanilla.bvh" --label vanilla \
        --motion "$base-kmcg.bvh" --label KMCG
done
# The same motions playing in a browser. A render built before .ci/install fetched three.js
# has no motion page: say so and go on (the rest of the quickstart does not need it).
mkdir -p "$out/pages"
motion_pages=()
for target in "${clinic_styles[@]:1}"; do
    name="${source_style}-to-${target}"
    reports="$out/client/reports/$name"
    if "$render" html --out "$out/pages/$name.html" --title "StyleBridge: $source_style -> $target" \
        --motion "$motion" --label "source ($source_style)" \
        --motion "$out/client/transfers/$name-vanilla.bvh" --label "vanilla -> $target" \
        --motion "$out/client/transfers/$name-kmcg.bvh" --label "KMCG -> $target" \
        --transfer "$reports-vanilla.json" --transfer "$reports-kmcg.json" 2> "$logs/render-html.log"; then
        motion_pages+=("$out/pages/$name.html")
    elif grep -q "built without the motion page" "$logs/render-html.log"; then
        echo "quickstart: no motion pages: $(cat "$logs/render-html.log")" >&2
        break
    else
        cat "$logs/render-html.log" >&2
        exit 1
    fi
done

# ---- stop the coordinator cleanly ---------------------------------------------------------------
# Before the audit: pings and listings are counted in memory and written as one "requests" record
# per key at shutdown (or every request_summary_interval), so the log is complete once it stops.
kill -TERM "${pids[0]}"
wait "${pids[0]}"
pids=()

# ---- 10. what crossed the boundary ---------------------------------------------------------------
step "audit: verify the hash chain and report what crossed the boundary"
"$coordinator" audit verify --store "$store"
"$coordinator" audit report --store "$store" | tee "$out/audit-report.txt"
"$coordinator" audit report --store "$store" --json > "$out/audit-report.json"
receipts=()
for receipt in "$out/client/receipts"/*.json; do receipts+=(--receipt "$receipt"); done
"$render" audit --store "$store" --out "$out/pages/audit.html" \
    --title "StyleBridge: audit of the quickstart" "${receipts[@]}"

step "done in $(( $(date +%s) - t0 )) s. Outputs:"
cat <<EOF
  the public base (consortium)      $out/$consortium/{public,keys,base}
  clinics' private data and adapters $out/clinics/<clinic>/{data,keys,model}
  coordinator store (registry, audit) $store
  client's motion and transfers      $out/client/motions, $out/client/transfers/*.bvh
  metrics (Table 1 and 2)            $out/evaluation/metrics.txt
  pictures                            $out/pictures/*.png
  pages (open in a browser)           ${motion_pages[*]:-(no motion pages: run .ci/install and .ci/build)}
  auditor's page (open in a browser)  $out/pages/audit.html
  audit report                        $out/audit-report.txt, audit-report.json
  logs                                $logs
EOF
