site_name: stlverify
site_description: >-
  Verify and learn Signal Temporal Logic objectives on Markov decision processes: F-MDP,
  tau-MDP, exact maximal satisfaction probabilities.
docs_dir: docs
# The griffe extension that docs/api/sphinx_roles.py holds is code, not a page.
exclude_docs: |
  *.py
strict: true

theme:
  name: readthedocs
  navigation_depth: 3

nav:
  - Home: index.md
  - Semantics (normative): semantics.md
  - The language: stl.md
  - Models, monitors and products: models.md
  - One problem, every answer: problem.md
  - Exact answers: solve.md
  - Learning and the case studies: learning.md
  - Theorem 1: theorem.md
  - Certified answers without the model: certify.md
  - Continuous stochastic systems: continuous.md
  - The command line: cli.md
  - Benchmarks: benchmarks.md
  - Testing: testing.md
  - API reference:
      - Overview: api/index.md
      - The Problem object: api/problem.md
      - STL: api/stl.md
      - MDPs: api/mdp.md
      - Monitors: api/monitors.md
      - Products and policies: api/product.md
      - Exact solving: api/solve.md
      - Learning: api/learn.md
      - Theorem 1: api/theorem.md
      - Experiments: api/experiments.md
      - Sweeps: api/sweep.md
      - Gymnasium environments: api/envs.md
      - Figures: api/plot.md
      - Storm: api/storm.md
      - Certification: api/certify.md
      - Continuous systems: api/systems.md
      - Hypothesis strategies: api/strategies.md
      - Errors, validation and files: api/errors.md

# Every link, anchor and nav entry is checked; with `strict` any of these fails the build.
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

markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/api/sphinx_roles.py:SphinxRoles
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
