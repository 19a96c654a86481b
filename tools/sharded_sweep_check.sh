#!/usr/bin/env bash
# A small sweep run whole and as N shards by GNU parallel, the shards merged:
# every file of the merge must equal the whole sweep's byte for byte.
#   tools/sharded_sweep_check.sh BIN OUTDIR [N]
set -euo pipefail
bin=$1 out=$2 n=${3:-4}
args=(--target whale --methods nn,nn-constant-depth --n 12 --seed 3 --renderer exact)
rm -rf "$out" && mkdir -p "$out"
"$bin" sweep "${args[@]}" --out "$out/whole" >/dev/null 2>&1
seq 1 "$n" | parallel --will-cite --halt now,fail=1 "$bin" sweep "${args[@]}" --shard {}/"$n" --out "$out/shard_{}" '>/dev/null 2>&1'
"$bin" merge $(seq -f "$out/shard_%g" 1 "$n") --out "$out/merged" >/dev/null 2>&1
files=$(cd "$out/whole" && ls)
for f in $files; do cmp "$out/whole/$f" "$out/merged/$f"; done
[[ "$(cd "$out/merged" && ls)" == "$files" ]]
echo "sharded sweep: $n shards by GNU parallel, merged, equal to the whole sweep byte for byte: $(echo $files | tr '\n' ' ')"
