#!/usr/bin/env bash
# Build the book offline and check the result.
#   book/build.sh            (from anywhere; installs nothing: pip install -e '.[book]' first)
#   book/build.sh --fresh    (empty the execution cache first: execute every chapter)
# Fails on: a stale book/problem-file.md (generated from sosvv/problemschema.py),
# any Sphinx warning (-W), any failing cell (raise_on_error; a cell
# error is never cached, so it fails every build until fixed), and any problem
# book/check_html.py finds in the HTML (remote scripts/stylesheets, missing
# images, error outputs, toc pages missing or not executed).
#
# Execution cache: chapters run through jupyter-cache (execute_notebooks: cache
# in _config.yml), in book/_build/.jupyter_cache. jupyter-cache matches a
# chapter by its code cells only, so this script keys the whole cache on
# everything else the chapters' outputs depend on (book/cache_key.py: the
# contents of the imported sosvv package, certificates/, examples/,
# benchmarks/, pyproject.toml, book's helpers and config, the Python version
# and installed distributions). The cache is kept only while that key is
# unchanged and emptied otherwise, so no output survives a change of the
# package or its data; a chapter whose code cells changed is re-executed by
# jupyter-cache itself. A first build (empty _build, as on a fresh clone in
# CI) executes every chapter. The HTML is always rebuilt from scratch.
#
# Limits: the whole build may take BOOK_TIMEOUT seconds (default 2400, room
# for a loaded 2-core machine: a fresh build measured 514 s wall, 230 s CPU,
# at load 5-6.6 on 2 cores; a cached one 26 s) and each cell the "timeout"
# of _config.yml. The build prints, per chapter, whether it was executed
# (and in how long) or taken from the cache, and its total time.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONDONTWRITEBYTECODE=1
# CI exports MPLBACKEND=Agg for the tests; in the notebook kernels that would
# hide every figure, so let ipykernel pick its inline backend.
unset MPLBACKEND

fresh=0
for arg in "$@"; do
  case "$arg" in
    --fresh) fresh=1 ;;
    *) echo "book/build.sh: unknown argument $arg (usage: book/build.sh [--fresh])" >&2; exit 2 ;;
  esac
done

if ! command -v jupyter-book >/dev/null 2>&1; then
  echo "book: jupyter-book is not installed (python3 -m pip install -e '.[book]')" >&2
  exit 1
fi
start=$(date +%s)
# The problem-file reference page is generated from the loader's schema; a stale
# page fails the build (regenerate: python3 -m sosvv.problemschema --write book/problem-file.md).
python3 -m sosvv.problemschema --check book/problem-file.md
cache=book/_build/.jupyter_cache
keyfile=$cache/sosvv-book.key
key=$(python3 book/cache_key.py)
if [ "$fresh" = 0 ] && [ -f "$keyfile" ] && [ "$(cat "$keyfile")" = "$key" ]; then
  echo "book: execution cache kept (key ${key:0:12}: package, data and environment unchanged)"
  jupyter-book clean book
else
  if [ -f "$keyfile" ] && [ "$fresh" = 0 ]; then
    echo "book: execution cache emptied (key ${key:0:12} differs from $(cut -c1-12 "$keyfile"))"
  else
    echo "book: executing every chapter (empty execution cache, key ${key:0:12})"
  fi
  jupyter-book clean book --all
fi
mkdir -p "$cache"
echo "$key" > "$keyfile"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
timeout --kill-after=30 "${BOOK_TIMEOUT:-2400}" \
  jupyter-book build book --builder html -W --keep-going 2>&1 | tee "$log" || status=$?
# What ran and what came from the cache, per chapter.
grep -E "Executed notebook in|Using cached notebook|Executing notebook failed" "$log" \
  | sed -E 's/\x1b\[[0-9;]*m//g; s#^.*/book/([^:]+): #  \1: #; s/ *\[mystnb.*$//' || true
if [ "$status" -ne 0 ]; then
  [ "$status" -eq 124 ] && echo "book: the build exceeded BOOK_TIMEOUT=${BOOK_TIMEOUT:-2400} s" >&2
  echo "book: build FAILED (exit $status) after $(( $(date +%s) - start )) s" >&2
  exit "$status"
fi
# A change made while the build ran must not be covered by the old key.
if [ "$(python3 book/cache_key.py)" != "$key" ]; then
  echo "book: sources changed during the build; the next build starts from an empty cache" >&2
  rm -f "$keyfile"
fi
python3 book/check_html.py book/_build/html
echo "book: built and checked in $(( $(date +%s) - start )) s -> book/_build/html/index.html"
