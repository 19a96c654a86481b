#!/usr/bin/env bash
# Runs the code blocks of the README and the docs as a new user would.
#
#   MS_BIN=target/debug/moment-servo MS_PYTHON=target/venv/bin/python tools/doc_blocks.sh [--list] [FILE.md...]
#
# The files: README.md, ARCHITECTURE.md, docs/**/*.md and results/*.md (or
# those named). The convention, by a fenced block's info string:
#
#   ```sh, ```bash       run by bash -euo pipefail, from the root of a scratch
#                        copy of the repository (no target/, .git or out/), the
#                        blocks one after another, so a block can use what an
#                        earlier one wrote. `moment-servo`, `cargo run --release --`
#                        and `target/release/moment-servo` stand for $MS_BIN.
#   ```python            run by $MS_PYTHON (a Python with the moment_servo wheel
#                        installed), from the same root; skipped, with a message,
#                        when MS_PYTHON is unset.
#   ```sh norun, ```python norun
#                        shown, not run: installs and builds, real hardware,
#                        ViSP, commands that take minutes or hours.
#   anything else        (text, toml, json, ...) not code to run.
#
# MS_BIN defaults to target/debug/moment-servo. MS_BLOCK_TIMEOUT (seconds,
# default 600) bounds each block. Prints each block's FILE:LINE and outcome;
# exits 1 if any block fails. --list prints what would run, runs nothing.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

list=0 files=()
for a in "$@"; do
  case $a in
    --list) list=1 ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    *) files+=("$a") ;;
  esac
done
if [[ ${#files[@]} -eq 0 ]]; then
  files=(README.md ARCHITECTURE.md)
  while IFS= read -r f; do files+=("$f"); done < <(find docs results -name '*.md' 2>/dev/null | LC_ALL=C sort)
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/blocks"

# Extract: one file per block, and a manifest: id, file, line, language, norun.
awk -v dir="$work/blocks" '
  function flush() { close(out) }
  FNR == 1 { inb = 0 }
  !inb && match($0, /^ *```+/) {
    ind = index($0, "`") - 1
    fence = substr($0, ind + 1, RLENGTH - ind)
    info = substr($0, RLENGTH + 1)
    gsub(/^[ \t]+|[ \t]+$/, "", info)
    n = split(info, w, /[ \t]+/)
    lang = (n > 0) ? w[1] : ""
    norun = 0
    for (i = 2; i <= n; i++) if (w[i] == "norun") norun = 1
    if (lang ~ /-norun$/) { norun = 1; sub(/-norun$/, "", lang) }
    id++
    out = sprintf("%s/%04d", dir, id)
    printf "%04d\t%s\t%d\t%s\t%d\n", id, FILENAME, FNR, lang, norun > (dir "/manifest")
    printf "" > out
    inb = 1
    next
  }
  inb {
    line = $0
    t = line; sub(/^ */, "", t)
    c = t; nb = gsub(/`/, "", c)
    if (t ~ /^```+[ \t]*$/ && nb >= length(fence)) { inb = 0; flush(); next }
    if (ind > 0 && substr(line, 1, ind) ~ /^ *$/) line = substr(line, ind + 1)
    print line > out
  }
' "${files[@]}"
[[ -f $work/blocks/manifest ]] || { echo "doc_blocks: no code blocks in ${files[*]}"; exit 0; }

bin=${MS_BIN:-target/debug/moment-servo}
[[ $bin == /* ]] || bin=$root/$bin
py=${MS_PYTHON:-}
[[ -z $py || $py == /* || $py != */* ]] || py=$root/$py
to=${MS_BLOCK_TIMEOUT:-600}

if [[ $list == 0 ]]; then
  [[ -x $bin ]] || { echo "doc_blocks: no binary at $bin (build it, or set MS_BIN)" >&2; exit 2; }
  # The scratch copy, and moment-servo on PATH.
  mkdir -p "$work/repo" "$work/bin"
  tar -C "$root" --exclude=./target --exclude=./.git --exclude=./out -cf - . | tar -C "$work/repo" -xf -
  ln -s "$bin" "$work/bin/moment-servo"
fi

fails=0 ran=0 skipped=0
while IFS=$'\t' read -r id file line lang norun; do
  where="$file:$line"
  case $lang in
    sh|bash|shell) kind=sh ;;
    python|py) kind=python ;;
    *) kind="" ;;
  esac
  if [[ -z $kind ]]; then
    echo "$where ${lang:-(none)}: not code to run"; skipped=$((skipped + 1)); continue
  fi
  if [[ $norun == 1 ]]; then
    echo "$where $kind norun: not run"; skipped=$((skipped + 1)); continue
  fi
  if [[ $kind == python && -z $py ]]; then
    echo "$where python: skipped (MS_PYTHON is unset)"; skipped=$((skipped + 1)); continue
  fi
  if [[ $list == 1 ]]; then
    echo "$where $kind: would run"; sed 's/^/    /' "$work/blocks/$id"; continue
  fi
  t0=$(date +%s)
  status=0
  if [[ $kind == sh ]]; then
    # A leading `cargo run --release --` or `target/release/moment-servo` is the binary under test.
    sed -E -e 's#(^|[;&|(]|&&|\|\|)([[:space:]]*)cargo run --release --( |$)#\1\2moment-servo\3#g' \
      -e 's#(^|[[:space:];&|(])target/release/moment-servo( |$)#\1moment-servo\2#g' "$work/blocks/$id" >"$work/blocks/$id.sh"
    (cd "$work/repo" && PATH="$work/bin:$PATH" timeout "$to" bash -euo pipefail "$work/blocks/$id.sh") >"$work/blocks/$id.log" 2>&1 || status=$?
  else
    (cd "$work/repo" && timeout "$to" "$py" "$work/blocks/$id") >"$work/blocks/$id.log" 2>&1 || status=$?
  fi
  t1=$(date +%s)
  ran=$((ran + 1))
  if [[ $status == 0 ]]; then
    echo "$where $kind: ok ($((t1 - t0)) s)"
  else
    fails=$((fails + 1))
    echo "$where $kind: FAILED (exit $status, $((t1 - t0)) s); the block and the end of its output:"
    sed 's/^/    | /' "$work/blocks/$id"
    tail -n 20 "$work/blocks/$id.log" | sed 's/^/    > /'
  fi
done <"$work/blocks/manifest"

[[ $list == 1 ]] && exit 0
echo "doc_blocks: $ran run, $fails failed, $skipped not run"
[[ $fails == 0 ]]
