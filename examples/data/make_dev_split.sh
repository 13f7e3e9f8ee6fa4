#!/usr/bin/env bash
# Makes the real-data development split that docs/transfer-quality.md and docs/privacy.md
# measure on, from a clone of Bandai-Namco-Research-Motiondataset (Kobayashi et al. 2023,
# github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset, CC BY-NC 4.0: it is
# never committed here).
#
#   examples/data/make_dev_split.sh DATASET OUT
#
# DATASET is the dataset's git directory (a clone, `git clone --bare`, or a mirror); its HEAD is
# read with `git show`, so no work tree is needed. OUT receives:
#   dev/walk/<style>/     dataset-2 straight walks, takes 011 and later (7 styles)
#   dev/turns/<style>/    dataset-2 walk-turn-left and walk-turn-right, every take
#   dev/d1_walk/<style>/  dataset-1 walks (15 styles)
#   tune/<style>/         the odd-numbered takes of dev/walk: settings are chosen on these
#   report/<style>/       the even-numbered takes of dev/walk: results are reported on these
#   audit/<style>/train/, audit/<style>/holdout/   for normal, elderly and exhausted: their
#                         dev/turns files, every 5th in sorted order (the 5th, 10th, ...) held out
#   LICENSE, README.md, SOURCE   the dataset's licence and readme, and the commit read
# Held out for acceptance and never extracted: dataset-2 walk takes 001-010 of every style.
# OUT must not exist yet (nothing is overwritten). Prints the number of files per folder.
set -euo pipefail

usage="usage: make_dev_split.sh DATASET OUT (DATASET: a git directory of the Bandai-Namco dataset)"
dataset=${1:?$usage}
out=${2:?$usage}
[ $# -eq 2 ] || { echo "$usage" >&2; exit 2; }
commit=$(git -C "$dataset" rev-parse --verify HEAD^{commit} 2>/dev/null) ||
    { echo "make_dev_split: $dataset is not a git directory with a HEAD commit ($usage)" >&2; exit 1; }
[ ! -e "$out" ] || { echo "make_dev_split: $out exists; give a new directory" >&2; exit 1; }

set2=dataset/Bandai-Namco-Research-Motiondataset-2
set1=dataset/Bandai-Namco-Research-Motiondataset-1
for part in "$set2/data" "$set1/data"; do
    git -C "$dataset" cat-file -e "$commit:$part" 2>/dev/null ||
        { echo "make_dev_split: $dataset has no $part at $commit (not this dataset?)" >&2; exit 1; }
done

mkdir -p "$out"
extract() {  # extract PATH_IN_REPO DEST_FILE
    mkdir -p "$(dirname "$2")"
    git -C "$dataset" show "$commit:$1" >"$2"
}

# Dataset 2: dataset-2_<content>_<style>_<take>.bvh
git -C "$dataset" ls-tree --name-only "$commit" "$set2/data/" | grep '\.bvh$' |
    while IFS= read -r path; do
        name=$(basename "$path" .bvh)
        IFS=_ read -r _ content style take <<<"$name"
        number=$((10#$take))
        case "$content" in
            walk)
                [ "$number" -gt 10 ] || continue  # the held-out acceptance takes
                extract "$path" "$out/dev/walk/$style/$name.bvh"
                if [ $((number % 2)) -eq 1 ]; then split=tune; else split=report; fi
                mkdir -p "$out/$split/$style"
                cp "$out/dev/walk/$style/$name.bvh" "$out/$split/$style/"
                ;;
            walk-turn-left | walk-turn-right)
                extract "$path" "$out/dev/turns/$style/$name.bvh"
                ;;
        esac
    done

# Dataset 1: dataset-1_<content>_<style>_<take>.bvh, walks only
git -C "$dataset" ls-tree --name-only "$commit" "$set1/data/" | grep '_walk_.*\.bvh$' |
    while IFS= read -r path; do
        name=$(basename "$path" .bvh)
        IFS=_ read -r _ _ style _ <<<"$name"
        extract "$path" "$out/dev/d1_walk/$style/$name.bvh"
    done

# The three private clinics' audit split (docs/privacy.md): every 5th turn file held out.
for style in normal elderly exhausted; do
    [ -d "$out/dev/turns/$style" ] || continue
    i=0
    while IFS= read -r file; do
        i=$((i + 1))
        if [ $((i % 5)) -eq 0 ]; then side=holdout; else side=train; fi
        mkdir -p "$out/audit/$style/$side"
        cp "$out/dev/turns/$style/$file" "$out/audit/$style/$side/"
    done < <(LC_ALL=C ls "$out/dev/turns/$style")
done

extract "$set2/LICENSE" "$out/LICENSE"
extract "$set2/README.md" "$out/README.md"
echo "$commit" >"$out/SOURCE"

for folder in "$out"/dev/* "$out"/tune "$out"/report "$out"/audit/*/*; do
    printf '%6d  %s\n' "$(find "$folder" -name '*.bvh' | wc -l)" "${folder#"$out"/}"
done
echo "held out, never extracted: dataset-2 walk takes 001-010 of every style"
