site_name: multipred
site_description: Multimodal predictive-coding place recognition (Pearson et al. 2021, reimplemented)
docs_dir: docs
site_dir: site
strict: true

# the committed reports are reached from the results page, not from the navigation
not_in_nav: |
  /results/**/report.md
  /results/*/README.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_if_no_docstring: true
            docstring_section_style: list

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own data: own-data.md
  - Your own robot: own-robot.md
  - On the robot: robot.md
  - Design:
      - MultiPredNet: pcn.md
      - The simulator: simulator.md
      - The analyses: analysis.md
      - JMVAE baselines: jmvae.md
      - Senses and scaling: modalities.md
      - The experiment runner: experiments.md
      - Online inference and the runtime: online.md
      - SLAM: slam.md
      - The paper's protocol: protocol.md
      - Testing: testing.md
  - Results: results/README.md
  - API reference:
      - api/index.md
      - MultiPredNet: api/pcn.md
      - Data: api/data.md
      - Analysis: api/analysis.md
      - Baselines: api/baselines.md
      - Online and export: api/online.md
      - Runtime: api/runtime.md
      - SLAM: api/slam.md
      - Experiments: api/experiments.md
      - Plots: api/plots.md
      - Simulation: api/simulation.md
