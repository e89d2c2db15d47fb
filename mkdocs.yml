site_name: cftlab
site_description: Simulate and verify cluster formation tracking of networked robot manipulators
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
exclude_docs: |
  hooks/
  tutorials/*.py
  tutorials/_*
  *.csv
hooks:
  - docs/hooks/performance.py
  - docs/hooks/tutorials.py
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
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
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: info
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - First run and its figures: tutorials/01_first_run.md
      - Reading results with xarray: tutorials/02_xarray.md
      - Your own network: tutorials/03_own_network.md
      - Your own controller: tutorials/04_own_controller.md
      - Your own robot: tutorials/05_own_robot.md
      - Your own leader: tutorials/06_own_leader.md
      - Faults and the robustness study: tutorials/07_faults_robustness.md
      - A sweep on a Dask cluster: tutorials/08_sweep_dask.md
      - A URDF arm: tutorials/09_urdf_arm.md
      - The fixed-time and learning studies: tutorials/10_studies.md
      - A digital controller, and MuJoCo as the plant: tutorials/11_digital_mujoco.md
  - How-to guides:
      - howto/index.md
      - URDF arms: howto/urdf.md
      - MuJoCo as the true plant: howto/mujoco.md
      - A digital controller: howto/sampled.md
      - The 3-D view in the browser: howto/viewer.md
      - Faults and events: howto/faults.md
      - Writing your own part: howto/extending.md
      - The robot and leader contracts: howto/robots-and-leaders.md
      - Sweeps and studies: howto/sweeps.md
      - Debugging a law uncompiled: debugging.md
  - The model:
      - The model as implemented: model.md
      - Where cftlab departs from the paper: departures.md
  - Numerics: numerics.md
  - Performance: performance.md
  - Reliability: reliability.md
  - The paper's claims: claims.md
  - API reference: api.md
  - Design: design.md
