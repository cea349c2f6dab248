# The API reference, generated from the docstrings: `mkdocs build --strict` (pip install
# '.[docs]'); the site goes to site/.
site_name: slungload
site_description: Cooperative transport of a cable-suspended payload by two rotorcraft
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Guides:
      - Command line: cli.md
      - Model: model.md
      - Plant: plant.md
      - Closed loop: closed-loop.md
      - PX4 parameters and calibration: px4.md
      - Your own vehicle: vehicles.md
      - Beyond the paper: beyond-the-paper.md
      - Optimal control: optimal.md
      - Input shaping and robustness: shaping.md
      - Mass estimation: mass-estimation.md
      - Campaigns: campaigns.md
      - Extending: extending.md
      - On-board code: onboard.md
  - API reference:
      - Overview: api/index.md
      - Parameters, limits, outputs, CLI: api/core-api.md
      - Model: api/model.md
      - Estimation: api/estimation.md
      - Control: api/control.md
      - Core: api/core.md
      - Simulation: api/sim.md
      - Analysis: api/analysis.md
      - Studies: api/studies.md
      - On-board code: api/onboard.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            # Sphinx roles (:func:`name` ...) in the docstrings become links
            extensions:
              - docs_ext/sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 3
            show_signature_annotations: true
            separate_signature: true
