# The gates CI runs, before each commit: `pre-commit install` once in a clone (pre-commit is in
# the dev extra). The hooks run the project's own pinned tools from its virtualenv, so they check
# exactly what CI checks and need no download.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy --strict
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
