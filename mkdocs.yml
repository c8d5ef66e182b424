site_name: PUMA 560 in MuJoCo
site_description: A voltage-driven PUMA 560 in MuJoCo, the tracking episodes and PID tuners of Mazhari & Kumar, and a Gymnasium environment
docs_dir: docs
strict: true
exclude_docs: |
  hooks/
  outputs/

hooks:
  - docs/hooks/site.py
  - docs/hooks/cli.py

extra_css:
  - stylesheets/extra.css

theme:
  name: material
  font: false  # the system's fonts: the site loads nothing from other hosts, and reads offline
  features:
    - navigation.sections
    - navigation.top
    - toc.integrate  # the page's sections in the left navigation: the content takes the right column's width
    - search.highlight
    - content.code.copy

plugins:
  - search
  - markdown-exec  # fast commands run at each build; see CONTRIBUTING.md, "Shown outputs"
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2
            docstring_options:
              warn_unknown_params: false  # "a, b: ..." documents several parameters in one entry
              warn_missing_types: false   # the types are in the signatures

markdown_extensions:
  - admonition
  - pymdownx.details  # collapsible blocks: the examples' sources
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:  # recorded outputs, docs/outputs/*.md, written by scripts/refresh_docs_outputs.py
      base_path: [docs, .]  # docs/outputs/, and the examples' sources from the repository's root
      check_paths: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Installation: installation.md
  - Tutorials:
      - Score gain sets: tutorials/score-gain-sets.md
      - Tune a PID: tutorials/tune-a-pid.md
      - Your own path and payload: tutorials/own-path-and-payload.md
      - Train a policy and compare it with the PID: tutorials/train-a-policy.md
      - Reproduce the paper: tutorials/reproduce-the-paper.md
      - Examples: examples.md
  - How-to:
      - Use the hardware preset: how-to/hardware-preset.md
      - Model-based control: how-to/model-based-control.md
      - Your own optimizer: how-to/your-own-optimizer.md
      - Benchmark your optimizer: benchmark.md
      - Compare methods by runtime to target: how-to/compare-by-runtime.md
      - Render a video: how-to/render.md
      - Run on a cluster: cluster.md
      - Analyse a controller: how-to/analyze.md
      - Scenarios in depth: scenarios.md
  - Explanation:
      - The model and its provenance: explanation/model.md
      - The episode and its defaults: episodes.md
      - Why the hardware preset: explanation/why-hardware.md
      - How each tuner works: explanation/tuners.md
      - Glossary: explanation/glossary.md
  - Reference:
      - CLI reference: reference/cli.md
      - Python API: reference/python-api.md
      - Puma560Track-v0: reference/environment.md
      - File formats: reference/file-formats.md
      - Changelog: changelog.md
      - Citing: citation.md
  - Results:
      - "Reproduction, paper preset": results/REPORT.md
      - "Reproduction, hardware preset": results/hardware/REPORT.md
      - Learned controllers: results/rl/REPORT.md
      - "The disturbance observer, hardware preset": results/observer/OBSERVER_hardware.md
      - "The disturbance observer, paper preset": results/observer/OBSERVER_paper.md
      - Training speed: results/rl/SPEED.md
      - The hardware preset, measured: hardware.md
      - Tuners, measured: tuners.md
