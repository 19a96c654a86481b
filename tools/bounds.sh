#!/usr/bin/env bash
# The project's size and hygiene bounds, checked in CI (.ci/run):
#
#   tools/bounds.sh            check, printing every figure it checks
#   tools/bounds.sh --write    first rewrite ARCHITECTURE.md's line counts, then check
#
# - README.md has at most 1000 words (`wc -w`);
# - crates/core/src has at most 7500 lines of Rust, counted as ARCHITECTURE.md
#   says (`find crates/NAME/src -name '*.rs' | xargs cat | wc -l`);
# - no file under crates/*/src names a `Result<_, String>` type;
# - ARCHITECTURE.md's line counts, the lines between `<!-- line-counts -->`
#   and `<!-- /line-counts -->`, are the tree's, rounded to 0.1k.
#
# Exits 1, naming the file, the count and the bound, when one fails.
set -euo pipefail
cd "$(dirname "$0")/.."

write=0
for a in "$@"; do
  case $a in
    --write) write=1 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "bounds.sh: unknown argument $a" >&2; exit 2 ;;
  esac
done

max_words=1000 max_core=7500
arch=ARCHITECTURE.md begin='<!-- line-counts -->' end='<!-- /line-counts -->'
fail=0

# ---- README.md's words -------------------------------------------------------
words=$(wc -w <README.md)
echo "bounds: README.md has $words words (at most $max_words)"
if ((words > max_words)); then
  echo "bounds: FAIL: README.md has $words words, more than $max_words"
  fail=1
fi

# ---- lines of Rust source ----------------------------------------------------
lines() { # DIR: lines of its .rs files, as ARCHITECTURE.md counts them
  if [[ -d $1 ]]; then find "$1" -name '*.rs' | xargs -r cat | wc -l; else echo 0; fi
}
k() { awk -v n="$1" 'BEGIN { printf "%.1fk", n / 1000 }'; } # 7893 -> 7.9k
declare -A n
for c in core vision workbench sim link arm; do n[$c]=$(lines "crates/$c/src"); done
n[python]=$(lines python/src)
n[root]=$(lines src)
echo "bounds: lines of Rust: core ${n[core]} (at most $max_core), vision ${n[vision]}, workbench ${n[workbench]}, sim ${n[sim]}, link ${n[link]}, arm ${n[arm]}, python ${n[python]}, src/ ${n[root]}"
if ((n[core] > max_core)); then
  echo "bounds: FAIL: crates/core/src has ${n[core]} lines of Rust, more than $max_core"
  fail=1
fi

# ---- no Result<_, String> ----------------------------------------------------
rc=0
hits=$(grep -rnE 'Result<[^;{]*,\s*String>' crates/*/src) || rc=$?
if ((rc == 0)); then
  echo "bounds: FAIL: Result<_, String> in crates/*/src:"
  echo "$hits"
  fail=1
elif ((rc == 1)); then
  echo "bounds: no Result<_, String> in crates/*/src"
else
  echo "bounds: FAIL: grep could not read crates/*/src"
  exit 1
fi

# ---- ARCHITECTURE.md's line counts -------------------------------------------
expected="Lines of Rust source (\`find crates/NAME/src -name '*.rs' | xargs cat | wc -l\`):
core $(k "${n[core]}"), vision $(k "${n[vision]}"), workbench $(k "${n[workbench]}"), sim $(k "${n[sim]}"), link $(k "${n[link]}"), arm $(k "${n[arm]}"),
python $(k "${n[python]}"), the root's \`src/\` $(k "${n[root]}")."
if [[ $(grep -cxF -- "$begin" "$arch") != 1 || $(grep -cxF -- "$end" "$arch") != 1 ]]; then
  echo "bounds: FAIL: $arch needs one '$begin' line and one '$end' line around its line counts"
  exit 1
fi
if [[ $write == 1 ]]; then
  tmp=$(mktemp)
  trap 'rm -f "$tmp"' EXIT
  awk -v b="$begin" -v e="$end" -v text="$expected" '
    $0 == b { print; print text; skip = 1; next }
    $0 == e { skip = 0 }
    !skip' "$arch" >"$tmp"
  cat "$tmp" >"$arch"
  echo "bounds: wrote the line counts into $arch"
fi
written=$(awk -v b="$begin" -v e="$end" '$0 == e { on = 0 } on; $0 == b { on = 1 }' "$arch")
if [[ $written == "$expected" ]]; then
  echo "bounds: $arch's line counts match the tree"
else
  echo "bounds: FAIL: $arch's line counts are stale (tools/bounds.sh --write rewrites them); expected:"
  echo "$expected"
  fail=1
fi

exit $fail
