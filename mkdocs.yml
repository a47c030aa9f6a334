# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (CI builds it; `mkdocs serve` to read it).
# docs/hooks.py generates the home page from README.md and the configuration reference from the presets.
site_name: thz-uav
site_description: MEC-enabled UAVs over sub-THz links, optimised by RMAPPO, with an optimisation reference, a lower bound and a scenario suite
docs_dir: docs
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Environments and integrations: envs.md
  - Configuration: configuration.md
  - Configuration reference: config-reference.md
  - The model's deviations from the paper: deviations.md
  - Results: results.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - API reference: api.md
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
# Links to files outside docs/ (the results, the lab notebook, the code) are checked by tests/test_links.py.
validation:
  links:
    not_found: info
    unrecognized_links: info
    absolute_links: info
exclude_docs: |
  hooks.py
