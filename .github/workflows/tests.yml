# The test suite on every push and pull request, as a newcomer runs it (the README's quick
# start), with MuJoCo and every open-source QP backend required rather than skipped (the
# replay's browser test runs where the runner has Chromium and its driver; .ci/run installs
# Debian's and requires it).
name: tests

on:
  push:
  pull_request:

jobs:
  pytest:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    env:
      WBMPC_REQUIRE_MUJOCO: "1"
      WBMPC_REQUIRE_BACKENDS: "1"
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install and run the tests
        run: python3 -m venv .venv && . .venv/bin/activate && pip install ".[test,all-solvers]" && pytest -q
