site_name: ballplate
site_description: Study runner for trajectory-tracking control of the ball-and-plate system
docs_dir: docs
site_dir: site
# Build scripts, not pages.
exclude_docs: |
  hooks.py
  griffe_rst_roles.py
hooks:
  - docs/hooks.py

theme:
  name: material
  font: false   # the system fonts: no requests to a font service
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
            filters: ["!^_"]
            extensions:
              - docs/griffe_rst_roles.py:RstRoles

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # the config reference includes a shipped config file; a missing file is an error
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

# Every broken link or anchor is a warning, so `mkdocs build --strict` fails on it.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Guide:
      - Reproducing the thesis: reproduction.md
      - Tracking at the torque limit: frontier.md
      - "Orbit MPC: the whole torque, online": orbit-mpc.md
      - Hardware realism: hardware.md
      - Identifying the plant: identify.md
      - Exporting a controller to C: export.md
      - Beyond the thesis: beyond.md
      - Reliability: reliability.md
      - Accuracy and performance: performance.md
      - Running on a cluster: cluster.md
      - Adding a controller: adding-a-controller.md
  - Reference:
      - Command line: cli.md
      - Configuration: config-reference.md
      - Conventions: conventions.md
      - Python API: python-api.md
      - API reference: api-reference.md
      - Architecture: architecture.md
