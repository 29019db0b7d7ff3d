# The documentation site: `make docs` builds it into out/site with warnings as errors
# (CI runs it); the pages are docs/*.md, the API reference is generated from the
# docstrings by mkdocstrings (docs/api.md's directives, written by tools/make_api_docs.py).
site_name: exorehab
site_description: Control, simulation and benchmarking of upper-limb rehabilitation exoskeletons
docs_dir: docs
site_dir: out/site
theme:
  name: readthedocs
nav:
  - Home: index.md
  - User guide: guide.md
  - Simulation: simulation.md
  - Controllers: controllers.md
  - Kinematics and active modes: active.md
  - Experiments: experiments.md
  - Benchmark: bench.md
  - Runtime: runtime.md
  - Device protocol: protocol.md
  - Safety case: safety.md
  - Therapist console: console.md
  - Robots: models.md
  - Conventions: conventions.md
  - Performance: performance.md
  - Architecture: architecture.md
  - API reference: api.md
markdown_extensions:
  - tables
  - fenced_code
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            docstring_style: null
validation:
  nav:
    omitted_files: warn
  links:
    not_found: warn
    anchors: warn
