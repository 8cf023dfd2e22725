# The docs site: `nox -s docs` builds it with --strict (offline: no plugin that fetches).
# docs/hooks.py writes the reference pages from the code at every build.
site_name: slcli
site_description: Cooperative slung-load transport by several quadrotors
docs_dir: docs
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  font: false   # system fonts: the build and the site load nothing from the network
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
            members_order: source
            show_root_heading: true
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
validation:
  links:
    anchors: warn
nav:
  - Home: index.md
  - Tutorials:
      - First run: tutorials/first-run.md
      - Reproducing the report: tutorials/reproduce-report.md
  - How-to guides:
      - Overrides: how-to/overrides.md
      - Sweeps: how-to/sweeps.md
      - Monte-Carlo studies: how-to/studies.md
      - Your own scenario: how-to/own-scenario.md
      - Faults: how-to/faults.md
      - Terrain and DEMs: how-to/terrain.md
      - Foxglove: how-to/foxglove.md
      - Videos of a run (slcli render): render.md
      - A run's data in Python, CSV, Parquet (slcli export, load_run): export.md
      - Wind: wind.md
      - Adding a plugin: adding-a-plugin.md
  - Reference:
      - Configuration keys: reference/config.md
      - Summary metrics: reference/metrics.md
      - MCAP channels: reference/mcap.md
      - Command line: reference/cli.md
      - Exit codes: reference/exit-codes.md
      - Outputs of a run: reference/outputs.md
      - Python API: reference/api.md
  - Results:
      - Reproduction: results/reproduction.md
      - Closed-loop modes: results/modes.md
      - Tuning: results/tuning.md
      - Model predictive control: mpc.md
      - Studies: results/studies.md
      - Faults: results/faults.md
      - Terrain: results/terrain.md
  - Developer guide:
      - Plugins: developer/plugins.md
      - Code map: developer/code-map.md
      - Testing: developer/testing.md
      - Mutation score: developer/mutation.md
      - Performance: developer/performance.md
  - Changelog: changelog.md
