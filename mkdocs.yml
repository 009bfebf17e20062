# The docs site: `make docs` builds it into site/ with warnings as errors (mkdocs --strict).
# mkdocs-material renders the docs/ pages as they are (Markdown, the same files the tests
# execute and link-check); mkdocstrings' Python handler renders the API reference from the
# numpydoc docstrings.
site_name: torchrl-pc
site_description: Deep reinforcement learning for process control, on TorchRL
docs_dir: docs
site_dir: site
strict: true
hooks:
  - tools/mkdocs_hooks.py   # reST roles of the numpydoc docstrings, as Sphinx would show them

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            heading_level: 2

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:          # docs/changelog.md includes CHANGELOG.md
      base_path: ["."]
      check_paths: true

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Your own plant: own_plant.md
  - Guide:
      - Plants: plants.md
      - The environment: environment.md
      - Learning: learning.md
      - Recipes: recipes.md
      - Config reference: config.md
      - Sweeps: sweeps.md
      - Evaluation: evaluation.md
      - Model error: model_error.md
      - Errors and guarantees: guarantees.md
      - Testing: testing.md
  - Studies:
      - Against the baselines: benchmarks/baselines.md
      - The catalogue: benchmarks/catalogue.md
      - Integrating and unstable plants: integrating_unstable.md
      - The quadruple tank: quadruple_tank.md
      - Nonlinear plants: nonlinear.md
      - Re-learning: benchmarks/relearn.md
      - Ablations: benchmarks/ablations.md
  - Benchmarks:
      - Environment throughput: benchmarks/env_throughput.md
      - Against pc-gym: benchmarks/compare_pcgym.md
      - "pc-gym's CSTR task": benchmarks/compare_pcgym_task.md
      - Scaling: benchmarks/scaling.md
      - Time to solve: benchmarks/time_to_solve.md
      - Against Stable-Baselines3: benchmarks/compare_sb3.md
      - Profile of a run: benchmarks/profile_training.md
      - Update cost: benchmarks/update_cost.md
      - Soak: benchmarks/soak.md
  - API reference:
      - Plants: api/plants.md
      - Environment: api/envs.md
      - Agents: api/agents.md
      - Training: api/training.md
      - Evaluation: api/evaluation.md
      - Baselines: api/baselines.md
      - Deployment, command line: api/deploy.md
  - Changelog: changelog.md
  - Mutants not killed: mutation_survivors.md
