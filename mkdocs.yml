site_name: motionsketch
site_description: >-
  Plan robot motions with the geometric heat flow (MotionSketch of Belabbas and Liu):
  a YAML problem in, an admissible path, its controls and their errors in HDF5 out.
docs_dir: docs
# build/ is ignored by git; `mkdocs build` writes the site there
site_dir: build/site
strict: true
# docs/hooks.py fills in the tables made from the code (the solver: keys, the HDF5 layout);
# it is the build's, not a page of the site
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py

theme:
  name: material
  # no web fonts: the site reads the same without a network
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

extra_css:
  - css/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  # the API reference (python-api.md) is written with `::: motionsketch_cli....` directives
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            # each name under its own heading, at the level below the page's sections
            show_root_heading: true
            show_root_full_path: true
            heading_level: 4
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: false

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Problem files: problem-files.md
  - Guide:
      - Non-holonomic systems: guide/nonholonomic.md
      - Obstacles: guide/obstacles.md
      - Robots from URDF: guide/robots.md
      - Systems with drift: guide/drift.md
      - Parameter sweeps: guide/sweeps.md
      - Timing, exports, viewer: guide/timing.md
  - The method: method.md
  - How to choose a solver: how-to-choose.md
  - Output (HDF5): output.md
  - Commands: cli.md
  - Limits and guarantees: guarantees.md
  - From Python: python-api.md
  - Extending: extending.md
  - Benchmarks: benchmarks.md
  - Development: development.md
