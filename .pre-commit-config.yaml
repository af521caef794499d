# `pip install pre-commit && pre-commit install`: the checks .ci/run's lint step makes, before each
# commit. Local hooks on the tools of the project's own environment (`pip install -e '.[test]'`),
# so the versions are the ones CI uses and nothing is fetched.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude --check
        language: system
        types_or: [python, pyi]
      - id: lint-imports
        name: layer contracts (import-linter)
        entry: lint-imports
        language: system
        pass_filenames: false
        files: ^coopgrasp/
