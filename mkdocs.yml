site_name: atpid
site_description: Simulation and predictive control of the Adaptive Tuned Particle Impact Damper
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to:
      - The paper's studies: howto/paper.md
      - Design maps and your own predictor: howto/design-maps.md
      - Closed loops: howto/closed-loops.md
      - Recordings in rerun: howto/recordings.md
      - A cluster: howto/cluster.md
      - Resume, faults and exit codes: howto/faults.md
  - Explanation:
      - The height decision: explanation/decision.md
      - How a sweep runs: explanation/sweeps.md
      - The integrator: explanation/integrator.md
      - Where this model and the paper part: explanation/paper.md
  - Reference:
      - Python API: reference/api.md
      - Result tables: reference/tables.md
      - Configuration: reference/config.md
      - Dependencies: reference/dependencies.md
  - Benchmarks: benchmarks.md
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
