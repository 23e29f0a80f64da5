# pre-commit (https://pre-commit.com): copy to .pre-commit-config.yaml at your
# repository's root and set the model and spec paths in the check hook.
repos:
  - repo: local
    hooks:
      - id: ivspec-lint
        name: ivspec lint
        entry: ivspec lint
        language: system
        files: \.ivs$
        require_serial: true
        pass_filenames: true
        stages: [pre-commit]
      - id: ivspec-check
        name: ivspec check
        # --quiet: one summary line; exits 1 on a VIOLATED property, 2 on UNKNOWN
        entry: ivspec check models/policy.onnx specs --quiet --timeout 30
        language: system
        files: \.(ivs|vnnlib|onnx)$
        pass_filenames: false
        stages: [pre-commit]
