# A reusable GitHub Action: verify sosvv certificate files with the independent checker.
#
#   - uses: OWNER/sosvv@main          # this repository, at a tag or commit you trust
#     with:
#       paths: certificates/valid
#       lock: certificates/lock.json
#
# It installs sosvv from the action's own checkout (no release needed), runs
# ci/sosvv-verify.sh (`sosvv verify PATHS --level A,B [--lock LOCK] --junit FILE`) and fails
# the job on any certificate that is not proved or not pinned. tests/test_ci_integration.py
# runs the same install line and script.
name: sosvv verify
description: Re-check sosvv certificate files (exact and rigorous levels) and their lock-file pins.
inputs:
  paths:
    description: Certificate files or folders (space-separated).
    default: certificates/valid
  lock:
    description: Lock file pinning every certificate's problem hash (empty for none).
    default: ""
  levels:
    description: Checker levels (A exact, B rigorous float, C falsification).
    default: "A,B"
  junit:
    description: JUnit XML report to write (empty for none).
    default: sosvv-verify.xml
  python-version:
    description: Python to run the checker with.
    default: "3.11"
runs:
  using: composite
  steps:
    - uses: actions/setup-python@v5
      with:
        python-version: ${{ inputs.python-version }}
    - name: Install sosvv from this action's checkout
      shell: bash
      run: python -m pip install --quiet "${{ github.action_path }}"
    - name: Verify the certificates
      shell: bash
      env:
        SOSVV_PATHS: ${{ inputs.paths }}
        SOSVV_LOCK: ${{ inputs.lock }}
        SOSVV_LEVELS: ${{ inputs.levels }}
        SOSVV_JUNIT: ${{ inputs.junit }}
      run: bash "${{ github.action_path }}/ci/sosvv-verify.sh"
