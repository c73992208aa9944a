site_name: jaxgear
site_description: Differentiable gear-transmission dynamics under aircraft maneuvers, in JAX
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: blue grey

nav:
  - Home: index.md
  - Model:
      - Conventions: conventions.md
      - Shafts: shafts.md
      - Casing: casing.md
      - Gear mesh: gear-mesh.md
      - Bearings: bearings.md
      - Maneuvers: maneuvers.md
      - Equations of motion: equations.md
      - Reduced basis and solver: solver.md
      - Modes and Campbell diagrams: modes.md
      - Periodic steady state and speed sweeps: steady-state.md
      - Gear trains: gear-trains.md
  - Using jaxgear:
      - Case file: case-file.md
      - Outputs: outputs.md
      - Reference cases: reference-cases.md
      - Scale-out and studies: scale-out.md
      - Shaft design: shaft-design.md
  - API reference:
      - api/index.md
      - Cases and build: api/cases.md
      - Maneuvers and simulation: api/simulate.md
      - Metrics and sweeps: api/metrics.md
      - Sensitivities and design: api/gradients.md
      - Modes, steady state and speed sweeps: api/steady.md
      - Elements: api/elements.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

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
            show_root_full_path: false
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
