# The docs site: `make docs` builds it into site/ with --strict (a broken link, a missing page
# or an API object griffe cannot find fails the build).
site_name: tactile-rl
site_description: Curiosity-driven modular reinforcement learning of tactile skills on PyTorch and TorchRL
docs_dir: docs
site_dir: site
validation:
  omitted_files: warn
  unrecognized_links: warn
  anchors: warn
exclude_docs: |
  *.py
  *.json
  *.csv
  figures/*.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            # envs/ and trainers/ install as tactile_rl.envs and tactile_rl.trainers
            # (pyproject's package-dir); this extension shows griffe where they are.
            extensions:
              - docs/griffe_package_dir.py:PackageDir
            docstring_style: google
            docstring_options:
              # the docstrings document related arguments together ("p, d: ...")
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: true
            members_order: source
            summary: true
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Start:
      - The command line: cli.md
      - A tour of the Python API: python-api.md
      - Your own env: gym-study.md
      - Continuous observations: continuous-envs.md
      - Skills on the env's own task: env-reward.md
      - How well curiosity explores: exploration-study.md
      - Released skill sets: pretrained.md
      - Sweeps: sweeps.md
      - Where things live: layout.md
  - The chain walk:
      - Figures 3 and 4: figures-chain-walk.md
      - Figure 5: fig5.md
  - The finger:
      - The simulated finger: finger.md
      - Figures 6, 7 and 11: figures-finger.md
      - Curious exploration on the finger: finger-curiosity.md
      - Figures 9 and 10: fig9-fig10.md
      - Figure 12: fig12.md
      - The signal pipeline: signal.md
      - Clustering recordings: cluster.md
      - The real finger: hardware.md
  - Design: design.md
  - Benchmarks: benchmarks.md
  - API reference:
      - api/index.md
      - The Markov model: api/model.md
      - LSPI: api/lspi.md
      - The agent: api/agent.md
      - Abstractors: api/abstractors.md
      - Transforms: api/transforms.md
      - Envs: api/envs.md
      - Trainers: api/trainers.md
