# The paper experiment in PyBullet on every push and pull request, against the committed
# results as the baseline: a gate miss or a regression fails the job, the JUnit XML feeds the
# test report, the Markdown summary becomes the job summary, and everything is kept as an
# artifact.
name: accuracy

on:
  push:
  pull_request:

jobs:
  paper-experiment:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install wbmpc
        run: python -m venv .venv && . .venv/bin/activate && pip install .
      - name: Evaluate against results/airbrush
        run: |
          . .venv/bin/activate
          wbmpc evaluate --out out/ci --workers 2 --baseline results/airbrush \
            --junit out/ci/junit.xml --summary out/ci/summary.md --timing-json out/ci/timing.json
      - name: Job summary
        if: always()
        run: cat out/ci/summary.md >> "$GITHUB_STEP_SUMMARY" || true
      - name: Keep the outputs
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: wbmpc-accuracy
          path: out/ci
