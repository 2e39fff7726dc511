site_name: vid2wam
site_description: Gymnasium envs for the Vid2WAM protocol, policy wrappers, an eval harness, leaderboards and the training pipeline
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Environments and protocol: envs.md
  - Policies and plugins: policies.md
  - Evaluation and leaderboards: eval.md
  - Suite schema: suite-schema.md
  - Training pipeline: training.md
  - Adding a benchmark: adding-a-benchmark.md
  - Measured performance: performance.md
  - Troubleshooting: troubleshooting.md
  - API reference: api.md
markdown_extensions:
  - tables
  - admonition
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
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
            heading_level: 3
validation:
  links:
    not_found: warn
    anchors: warn
