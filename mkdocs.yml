# nanopos documentation site: `make docs` (mkdocs build --strict) writes site/ (not tracked).
# Guides are the Markdown pages of docs/ as they are; the API reference is rendered from the
# numpydoc docstrings by mkdocstrings; the worked examples are the scripts of examples/, shown
# with pymdownx.snippets, their figures made at build time by docs/hooks.py.
site_name: nanopos
site_description: Models, design tools, controllers and a digital twin for flexure-based, large-range nanopositioning systems
site_dir: site
docs_dir: docs
use_directory_urls: false
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false            # no web fonts: the site works offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            show_if_no_docstring: false

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

nav:
  - Getting started:
      - index.md
      - getting-started.md
  - Guides:
      - Architecture: architecture.md
      - Chapter II design tools: design.md
      - Flexure dynamics: flexure.md
      - Identification: identify.md
      - Loop analysis and shaping: control.md
      - Digital twin: twin.md
      - Iterative learning control: ilc.md
      - Export to C99: export.md
      - Figures: plot.md
      - Hardening: hardening.md
      - Fuzz suite: fuzz.md
  - Examples:
      - examples/index.md
      - Thesis single axis, plant to ILC: examples/thesis_single_axis.md
      - XY stage and its NMP zeros: examples/xy_nmp_zeros.md
      - Your own stage: examples/voice_coil_stage.md
      - Identify a plant from a log: examples/identify_from_log.md
      - ILC offline against a rig: examples/ilc_offline.md
  - API reference:
      - api/index.md
      - nanopos (entry points): api/nanopos.md
      - nanopos.system: api/system.md
      - nanopos.plant: api/plant.md
      - nanopos.sim: api/sim.md
      - nanopos.control: api/control.md
      - nanopos.control.ilc: api/ilc.md
      - nanopos.identify: api/identify.md
      - nanopos.flexure: api/flexure.md
      - nanopos.actuator: api/actuator.md
      - nanopos.electronics: api/electronics.md
      - nanopos.thermal: api/thermal.md
      - nanopos.export: api/export.md
      - nanopos.plot: api/plot.md
  - Reproduction report: reproduction-report.md
  - Thesis notes: thesis-notes.md
