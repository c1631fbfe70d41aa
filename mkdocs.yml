# The documentation site: `make docs` builds it into site/, `make test` builds it with --strict.
site_name: AFP cell digital twin
site_description: A digital twin of a two-robot automated fiber placement cell
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: blue grey
# docs/ also holds the scripts that make the pages' figures and tables (python -m docs.NAME).
exclude_docs: |
  *.py
  __pycache__/
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.superfences
nav:
  - Home: index.md
  - User guide:
      - guide/index.md
      - The page: guide/page.md
      - The command line: guide/command-line.md
      - Scenario options: guide/options.md
      - Studies: guide/studies.md
      - Tuning: guide/tuning.md
      - The tow as laid: guide/placement.md
      - Cell logs: guide/cell-logs.md
      - Shadow mode: guide/shadow.md
      - File formats: guide/files.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Changelog: CHANGELOG.md
