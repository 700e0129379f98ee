#!/usr/bin/env bash
# Build the book offline from an empty _build and check the result.
#   book/build.sh        (from anywhere; installs nothing: pip install -e '.[book]' first)
# Fails on: any Sphinx warning (-W), any failing cell (raise_on_error), and any
# problem book/check_html.py finds in the HTML (remote scripts/stylesheets,
# missing images, error outputs, toc pages missing or not executed).
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONDONTWRITEBYTECODE=1
# CI exports MPLBACKEND=Agg for the tests; in the notebook kernels that would
# hide every figure, so let ipykernel pick its inline backend.
unset MPLBACKEND

if ! command -v jupyter-book >/dev/null 2>&1; then
  echo "book: jupyter-book is not installed (python3 -m pip install -e '.[book]')" >&2
  exit 1
fi
start=$(date +%s)
jupyter-book clean book --all
timeout 900 jupyter-book build book --builder html -W --keep-going
python3 book/check_html.py book/_build/html
echo "book: built and checked in $(( $(date +%s) - start )) s -> book/_build/html/index.html"
