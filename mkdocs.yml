site_name: tao-opt
site_description: Topologically Assisted Optimization of expensive, noisy black-box objectives
site_url: https://tao-opt.github.io/tao-opt/
repo_url: https://github.com/tao-opt/tao-opt
repo_name: tao-opt/tao-opt
edit_uri: edit/main/docs/
copyright: tao-opt developers, MIT licence

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/api_pages.py

exclude_docs: |
  hooks/
  make_figures.py
  ARCHITECTURE.md

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [build/api-src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            # TODO(lead): set back to true once the docstrings of the files owned by others follow
            # the Google style (one "name: description" per parameter); see the docs branch report.
            docstring_options:
              warnings: false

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
  - pymdownx.arithmatex:
      generic: true

extra_javascript:
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - guide/index.md
      - The optimizer: guide/optimizer.md
      - The archive: guide/archive.md
      - Analysis: guide/analysis.md
      - Stopping and stages: guide/stopping-and-stages.md
      - Parallel and distributed runs: guide/parallel-and-distributed.md
      - Integrations: guide/integrations.md
      - Command line: guide/command-line.md
      - Plots: guide/plots.md
  - Method:
      - method.md
      - Method notes: method-notes.md
  - Rotor study: rotor-study.md
  - Benchmarks:
      - benchmarks/index.md
      - Stop-rule suite: benchmarks/suite.md
      - Landscapes nobody tuned on: benchmarks/unseen.md
      - A second unseen check: benchmarks/unseen2.md
      - Deterministic objectives with numerical noise: benchmarks/frozen.md
      - "Tuning of 0024: before": benchmarks/tuning-0024-before.md
      - "Tuning of 0024: after": benchmarks/tuning-0024.md
      - "Tuning of 0025: before, N = 10": benchmarks/tuning-0025-before-n10.md
      - "Tuning of 0025: after": benchmarks/tuning-0025.md
      - Stopping against a fixed budget: benchmarks/stopping.md
      - Corner optimum: benchmarks/corner.md
      - Ellipsoid with additive noise: benchmarks/ellipsoid-noise.md
      - A stop at half the budget: benchmarks/half-budget.md
      - "A stop at half the budget: reporting seeds, N = 10": benchmarks/half-budget-report.md
      - A stop on an elite flat within the noise: benchmarks/elite-flat.md
      - The final confirmation's pick: benchmarks/final-pick.md
      - Ascents from one-sided maxima: benchmarks/one-sided-starts.md
      - A valley-following stage: benchmarks/valley-stage.md
      - Monitor cost: benchmarks/monitor.md
      - Analysis cost: benchmarks/analysis.md
      - Rotor evaluation: benchmarks/bemt.md
      - Ask/tell loop: benchmarks/ask-tell.md
      - Asynchronous runs: benchmarks/runner.md
      - Fuzzing campaign: benchmarks/fuzz.md
      - "History (recorded by hand)":
          - Stopping: benchmarks/stopping-recorded.md
          - Monitor cost: benchmarks/monitor-recorded.md
          - Analysis cost: benchmarks/analysis-recorded.md
          - Ask/tell loop: benchmarks/ask-tell-recorded.md
          - Asynchronous runs: benchmarks/runner-recorded.md
  - Design records:
      - design/index.md
      - design/0001-ask-tell-baseline.md
      - design/0002-stop-rule-window.md
      - design/0003-elite-condition.md
      - design/0004-corrected-noise-estimator.md
      - design/0005-graph-k.md
      - design/0006-erm-normalized-step.md
      - design/0007-fixed-budget.md
      - design/0008-bemt-smallest-inflow-root.md
      - design/0009-depth-only-when-decisive.md
      - design/0010-expand-bounds-first.md
      - design/0011-documentation-site.md
      - design/0012-local-noise-and-basin-test.md
      - design/0013-evidence-before-a-verdict.md
      - design/0014-flat-directions.md
      - design/0015-stencil-widening.md
      - design/0016-no-harm-at-the-box.md
      - design/0017-resolution-reached.md
      - design/0018-one-optimizer-per-archive-object.md
      - design/0019-noise-at-the-best-point.md
      - design/0020-valley-stage-measured.md
      - design/0021-final-confirmation.md
      - design/0022-quadratic-model-point.md
      - design/0023-narrowing-model-steps.md
      - design/0024-basin-metric-count.md
      - design/0025-widen-when-not-located.md
      - design/0026-unseen-landscapes.md
      - design/0027-deterministic-numerical-noise.md
      - design/0028-sharp-peak-and-flat-elite-diagnosed.md
      - design/0029-hand-back-when-the-stage-finds-nothing.md
      - design/0030-cone-harm-three-pilots-refused.md
      - design/0031-refine-the-stencil-at-a-sharp-top.md
      - design/0032-quasi-newton-polish.md
      - design/0033-elite-flat-within-the-noise-refused.md
      - design/0034-second-unseen-check.md
      - design/0035-one-sided-starts.md
      - design/0036-final-pick-by-new-evaluations.md
      - design/0037-no-scipy-stats-import.md
      - design/0038-stage-pick-stays-pooled.md
      - design/0039-noise-level-option.md
      - design/0040-reproducible-per-machine.md
      - design/0041-noise-free-test-for-one-basin.md
      - design/0042-stage-points-stay-in-the-selection.md
      - design/0043-no-ascent-on-a-packed-elite.md
  - API reference:
      - api/index.md
  - Changelog: changelog.md
  - Contributing: contributing.md
