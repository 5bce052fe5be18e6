# The documentation site: `make docs` builds it into site/ with --strict (a broken link,
# reference or missing page fails), `make docs-check` opens it in headless Chromium.
site_name: mrpp-bench
site_description: >-
  Multi-robot path planning benchmark: PettingZoo environments with static and moving
  obstacles, classical planners, MAPF solvers and learned policies under one set of metrics.
docs_dir: docs
site_dir: site
# Plain file links (site/index.html opens from disk, as the browser check does).
use_directory_urls: false
# Broken anchors fail the strict build too.
validation:
  anchors: warn
exclude_docs: |
  *.py
theme:
  name: material
  # Fonts from the page itself: no request to Google's servers (the site works offline).
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo
nav:
  - Getting started: index.md
  - Environments:
      - Overview: environments.md
      - The study (Paper): env/paper.md
      - Random and Moving: env/random.md
      - Maze: env/maze.md
      - Rooms: env/rooms.md
      - Warehouse: env/warehouse.md
      - Dense: env/dense.md
      - Lifelong Warehouse: env/lifelong-warehouse.md
      - Lifelong Random: env/lifelong-random.md
      - Lifelong Rooms: env/lifelong-rooms.md
      - MovingAI maps: env/movingai.md
  - Rules and metrics: rules.md
  - Methods: methods.md
  - Training: learning.md
  - Sweeps and reports: sweeps.md
  - Recordings and speed: recordings-and-speed.md
  - Learning libraries: adapters.md
  - The 2019 study: study.md
  - Results:
      - Reference: results/reference.md
      - Reference, classical MAPF: results/reference-classical.md
      - Lifelong: results/lifelong.md
      - The study's static tables: results/study-static.md
      - Full static protocol: results/paper-static-full.md
      - Training archive: results/training-archive.md
      - General-family DQNs: results/general-demo.md
      - Checkpoints: checkpoints.md
      - Benchmarks: benchmarks.md
  - Changelog: changelog.md
  - API reference: api.md
plugins:
  - search
  # Search from file:// too (site/index.html opened from disk): the index ships in a script
  # and the worker runs in an iframe (the shim under extra.polyfills, vendored: no network).
  - offline
  - gen-files:
      scripts:
        - docs/gen_pages.py
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
extra:
  polyfills:
    - assets/iframe-worker/shim.js
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
