site_name: cloth-env
site_description: A Gymnasium cloth-manipulation environment on a fast Numba mass-spring simulator
docs_dir: docs
site_dir: site
strict: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Simulator: simulator.md
  - Environment: environment.md
  - Benchmark: benchmark.md
  - Integrators: integrators.md
  - Accuracy and stability: accuracy-stability.md
  - Performance: performance.md
  - Training and results: training.md
  - Training notes: training-notes.md
  - Planner dataset (Minari): dataset.md
  - Scaling out on Ray: ray.md
  - Notebooks:
      - Integrators study: notebooks/integrators.ipynb
      - Training walkthrough: notebooks/training.ipynb
  - API reference:
      - Simulator (cloth_env.sim): api/sim.md
      - Environments (cloth_env.envs): api/envs.md
      - Agents (agents): api/agents.md
      - Benchmarks (cloth_env.bench): api/bench.md
  - Changelog: changelog.md

# Files that pages include with `--8<--` (script outputs) are not pages of their own.
exclude_docs: |
  /results/
  /accuracy.md
  /stability.md
  /render_notebooks.py
  /hooks/
  /proposals/

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

hooks:
  - docs/hooks/sphinx_roles.py
  - docs/hooks/provenance.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
    - search.suggest
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_section_style: table
            show_source: true
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
            merge_init_into_class: true

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - md_in_html
  - tables
  - footnotes
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      # `--8<-- "docs/results/kernel.md"`: paths from the repository root; a missing file fails the build.
      base_path: ["."]
      check_paths: true
