site_name: ilqg-envs
site_description: Inverse linear-quadratic-Gaussian games, transferability, and a PettingZoo environment suite
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_pages.py
  - mkdocstrings:
      default_handler: python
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
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
exclude_docs: |
  gen_pages.py
nav:
  - Overview: index.md
  - Installation: installation.md
  - Environments: envs/index.md
  - MARL clients: clients.md
  - Scenarios: scenarios.md
  - The authors' games: authors-games.md
  - Math:
      - Conventions and the game model: conventions.md
      - Derivations: derivations.md
  - Inverse identifier: inverse.md
  - Transferability: transferability.md
  - Benchmarks:
      - Measured results: benchmarks.md
      - Reward recovery (IRL): irl.md
      - RL benchmark: rl-benchmark.md
  - Experiments:
      - The experiment layer: experiments.md
      - Sweeps: sweep.md
      - Saved models: models.md
  - API reference: api/index.md
