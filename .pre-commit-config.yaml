# The same checks as `make check`, on every commit: `.venv/bin/pre-commit install` once (make creates .venv).
# Local hooks on the project's own venv, so nothing is fetched and the versions are pyproject.toml's.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint, import order, bugbear, pyupgrade)
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: lint-imports
        name: import contracts (layers, no cycles)
        entry: .venv/bin/lint-imports
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy (schemas, runtime, service cores)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
