# The documentation site: `pip install ".[docs]" && mkdocs build --strict` (docs/index.md).
# The tutorials (docs/tutorials/*.ipynb) are executed on every build by docs/hooks/notebooks.py.
site_name: dcmg
site_description: Cyber-physical DC microgrids with nested nonlinear distributed control
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  font: false            # system fonts: the site fetches nothing, works offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    primary: indigo

nav:
  - Home: index.md
  - Tutorials:
      - tutorials/index.md
      - Getting started: tutorials/getting-started.ipynb
      - Your own grid from an empty file: tutorials/own-grid.ipynb
      - Comparing controllers: tutorials/comparing-controllers.ipynb
      - Constant-power loads and the loadability limit: tutorials/constant-power.ipynb
      - Links, delays and the delay margin: tutorials/links-and-delays.ipynb
      - A Monte-Carlo study on a Dask cluster: tutorials/monte-carlo-study.ipynb
      - Importing a MATPOWER feeder, scaling up: tutorials/feeders.ipynb
  - How-to guides:
      - Write a case file: case-file.md
      - Import or generate a feeder: feeders.md
      - Add a controller: controllers.md
      - Run a study (on a cluster too): studies.md
      - Co-simulate (HELICS, FMI): cosim.md
      - Reproduce the paper: reproduce.md
      - Draw interactive figures: interactive.md
  - Explanations:
      - The model and the numerics: model.md
      - The stability certificate: certificate.md
      - Small-signal analysis: small-signal.md
      - Beyond the paper: beyond.md
      - The benchmark grids: cases.md
      - Robustness to bad input: robustness.md
      - Architecture: architecture.md
  - Reference:
      - Python API: reference/api.md
      - Command line: reference/cli.md
      - Generated tables (parameters, controllers, studies): reference/tables.md

plugins:
  - search
  - mkdocs-jupyter:
      execute: false          # the hook executes them (timed, in parallel, errors fail the build)
      include_source: true
      ignore_h1_titles: true
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 3

hooks:
  - docs/hooks/notebooks.py
  - docs/hooks/links.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - mkdocs-click

exclude_docs: |
  hooks/
