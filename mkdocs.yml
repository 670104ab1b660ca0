site_name: pvr-gym
site_description: Visuo-motor robot learning on frozen pre-trained visual representations
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Install and the two commands: install.md
  - Using it:
      - Environments: environments.md
      - Perturbations: perturbations.md
      - Vector envs, SB3 and imitation: vector-sb3.md
      - The PVR zoo and trust: zoo.md
      - Learning (BC, heads, transformer): learning.md
      - Analysis (probe, attention): analysis.md
  - Benchmarking:
      - The benchmark and its suites: benchmark.md
      - Benchmark a new PVR: new-pvr.md
      - The leaderboard and verification: leaderboard.md
      - The paper, side by side: paper.md
  - Measured tables:
      - Corruption severities (pvr-gym scale): corruption-severity.md
      - Corruption severities (ImageNet-C levels): corruption-severity-imagenet-c.md
  - Engineering:
      - Performance: performance.md
      - Architecture: architecture.md
      - Testing: testing.md
      - Limitations: limitations.md
  - API reference: api.md
