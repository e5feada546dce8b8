# The documentation site: `mkdocs build --strict` (tests/test_docs_site.py builds it in the suite),
# `mkdocs serve` to read it locally. The reference pages under reference/ (CLI, REST and
# WebSocket, settings, scenario file, NMPC config) and the home page (the README) are generated
# from the code by docs/hooks/reference.py on every build; the Python API by mkdocstrings.
site_name: sloshless
site_description: Carry cups of water with a mobile manipulator without spilling.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/

hooks:
  - docs/hooks/reference.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/hooks/griffe_roles.py:SphinxRoles
            docstring_style: google
            show_root_heading: true
            show_source: false
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2

# Everything MkDocs can check is an error under --strict: a link to a missing page or file, a
# missing #anchor, a page left out of the nav.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  links:
    not_found: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Examples: examples.md
  - Concepts: concepts.md
  - How-to guides:
      - Carry your own payload: payload.md
      - Obstacles and motion capture: obstacles.md
      - Connect a real robot over rosbridge: robot.md
      - Robustness sweeps on Ray: sweeps.md
      - Recordings and Foxglove: recordings.md
      - Write a scenario: scenarios.md
      - Check a MoveIt trajectory: trajectory-check.md
      - Run the operator service: service.md
  - Reference:
      - The sloshless command: cli.md
      - Command-line reference: reference/cli.md
      - REST and WebSocket API: api.md
      - REST and WebSocket reference: reference/rest.md
      - Settings: settings.md
      - Settings reference: reference/settings.md
      - Scenario file reference: reference/scenario.md
      - NMPC configuration reference: reference/nmpc-config.md
      - Trajectory file reference: reference/trajectory-file.md
      - Python API: reference/python.md
  - Results:
      - Results: results.md
      - The RL study: rl/README.md
      - "RL: the waiter task": rl/water.md
      - "RL: a whole-body student of the NMPC": rl/wholebody.md
      - RL study table: rl/table.md
      - RL study, continuous reward: rl/continuous/table.md
      - "RL study on the waiter task: table": rl/water-study/table.md
  - Development notes: notes.md
