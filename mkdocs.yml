site_name: avmap
site_description: Speech-driven lip animation by Fused HMM inversion
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Drive a face from audio: usage.md
  - Integration and exports: integration.md
  - Live from a microphone: live.md
  - Corpora: corpus.md
  - New voices and speakers: voices.md
  - The method: method.md
  - Synthesis methods: methods.md
  - Configuration: configuration.md
  - Outputs: outputs.md
  - Scale-out: scale-out.md
  - Benchmarks: benchmarks.md
  - Troubleshooting: troubleshooting.md
  - API reference: api.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
exclude_docs: |
  benchmarks/*.md
