#!/usr/bin/env bash
# Verify sosvv certificates in a user's CI: the body of the GitHub Action (action.yml) and
# usable as is in any CI system. Settings come from the environment:
#   SOSVV_PATHS   files or folders to verify (space-separated; default certificates/valid)
#   SOSVV_LOCK    lock file pinning the problem hashes (optional; with it, unpinned files fail)
#   SOSVV_LEVELS  checker levels (default A,B)
#   SOSVV_JUNIT   JUnit XML report to write (default sosvv-verify.xml; empty: none)
# Exit status is sosvv verify's: 0 proved, 1 rejected / stale pin / unpinned, 2 malformed.
set -uo pipefail
paths=${SOSVV_PATHS:-certificates/valid}
args=(verify)
read -r -a files <<<"$paths"
args+=("${files[@]}" --level "${SOSVV_LEVELS:-A,B}")
[ -n "${SOSVV_LOCK:-}" ] && args+=(--lock "$SOSVV_LOCK")
junit=${SOSVV_JUNIT-sosvv-verify.xml}
[ -n "$junit" ] && args+=(--junit "$junit")
if ! command -v sosvv >/dev/null 2>&1; then
  echo "sosvv-verify: the sosvv command is not installed (python -m pip install <sosvv checkout or git URL>)" >&2
  exit 2
fi
sosvv "${args[@]}"
