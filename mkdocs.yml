site_name: torsioride
site_description: A semi-active suspension control benchmark of an articulated forestry skidder (Gymnasium environment, classic controllers, SB3 and ES agents)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
exclude_docs: |
  calibration_report.json
nav:
  - Getting started: index.md
  - Environment: environment.md
  - Model: model.md
  - Parameters: parameters.md
  - Controllers: controllers.md
  - "Long-horizon MPC and the bound": controllers_nmpc.md
  - Training: training.md
  - Evaluation and benchmark:
      - Evaluation: evaluation.md
      - Benchmark: benchmark.md
  - Tuning: tuning.md
  - API reference:
      - Environments: reference/envs.md
      - Controllers: reference/control.md
      - Wrappers and SB3: reference/wrappers.md
  - Controllers and agents (map): agents.md
  - Notes:
      - notes/index.md
      - notes/2026-12-13-oracle-residual-search.md
      - notes/2026-12-13-semi-active-bound.md
      - notes/2026-12-16-calibration.md
      - notes/2026-12-20-rho-and-horizon.md
      - notes/2026-12-20-ppo-passive-twin.md
      - notes/2026-12-21-es-settings.md
      - notes/2026-12-21-randomisation.md
      - notes/2026-12-21-learned-agents.md
