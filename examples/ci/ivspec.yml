# GitHub Actions: lint every property file and check the policy on every push.
# Copy to .github/workflows/ivspec.yml and set MODEL and SPECS for your repository.
#
# The job fails when a property is VIOLATED (exit 1) or UNKNOWN (exit 2); the JUnit
# report lists each property as a test, and the JSON report, the counterexamples and
# the unsafe sub-areas are kept as an artifact.
name: ivspec

on:
  push:
  pull_request:

env:
  MODEL: models/policy.onnx
  SPECS: specs

jobs:
  properties:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install ivspec
        run: python -m pip install ivspec

      - name: Lint the property files
        run: find "$SPECS" -name '*.ivs' -print0 | xargs -0 -r ivspec lint

      - name: Check the policy
        # CI is set on GitHub runners: progress comes as plain lines, no colour.
        run: >
          ivspec check "$MODEL" "$SPECS"
          --timeout 120
          --json ivspec-report.json
          --junit ivspec-junit.xml
          --counterexamples ivspec-counterexamples.csv
          --unsafe-areas ivspec-unsafe-areas.npz

      - name: Keep the reports
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: ivspec-reports
          path: ivspec-*
          if-no-files-found: ignore

      - name: Show properties as tests
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: ivspec-junit.xml
          check_name: ivspec properties
