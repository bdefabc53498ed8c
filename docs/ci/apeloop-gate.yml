# A GitHub Actions workflow that gates your estimator on apeloop's CI preset.
# Copy it to .github/workflows/apeloop-gate.yml in your estimator's repository and adapt the
# three variables below. It sets apeloop up (system packages included), runs the 6 fixed seeds
# of the `ci` preset on each task, and fails the job when success drops or the median target
# error grows beyond what those few episodes can tell apart (apeloop check: exit 1 regression,
# exit 2 bad input or environment).
#
# Record the baselines once, from a run you trust, and commit them:
#   apeloop eval --task OpenDrawer-v2 --estimator mine --preset ci --out runs/ci-OpenDrawer-v2
#   apeloop check runs/ci-OpenDrawer-v2 --baseline baselines/ci-OpenDrawer-v2.json --write-baseline
name: apeloop gate
on: [push, pull_request]

env:
  APELOOP_REF: main                 # the apeloop revision to evaluate with
  ESTIMATOR: mine                   # your estimator's spec, NAME[:key=value,...]
  BASELINES: baselines              # directory of ci-<task>.json baselines in your repository

jobs:
  gate:
    runs-on: ubuntu-24.04
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/checkout@v4
        with:
          repository: apeloop/apeloop   # where your copy of apeloop lives
          ref: ${{ env.APELOOP_REF }}
          path: apeloop
      - name: Set up apeloop (Vulkan for CPU rendering, .venv with torch CPU and apeloop)
        run: bash apeloop/scripts/setup.sh
      - name: Install your estimator into apeloop's environment (it registers an apeloop.estimators entry point)
        run: apeloop/.venv/bin/pip install -e .
      - name: Closed-loop CI preset and gate, each task
        run: |
          for task in OpenDrawer-v2 OpenLaptop-v2; do
            apeloop/.venv/bin/apeloop eval --task "$task" --estimator "$ESTIMATOR" --preset ci \
              --workers 2 --quiet --out "runs/ci-$task"
            apeloop/.venv/bin/apeloop check "runs/ci-$task" --baseline "$BASELINES/ci-$task.json"
          done
      - name: Report
        if: always()
        run: apeloop/.venv/bin/apeloop report runs/ci-* --out runs/report
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: apeloop-report
          path: runs/
