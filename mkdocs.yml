# The doc site: `mkdocs build --strict` (pip install 'sphysics_rough[docs]'); tests/test_docs_site.py
# builds it in the suite, warnings as errors. The pages are docs/*.md; the case reference is
# generated (tools/gen_case_reference.py), the API reference read from the docstrings (mkdocstrings).
site_name: sphysics_rough
site_description: Weakly compressible SPH of turbulent open-channel flow over rough beds
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - admonition
  - attr_list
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
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
validation:
  omitted_files: info
  absolute_links: info
  unrecognized_links: warn
  links:
    not_found: warn
    anchors: warn
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Reference:
      - Case files: reference/case-keys.md
      - Python API: reference/api.md
  - The model:
      - Architecture: architecture.md
      - Rough bed and drag: roughness.md
      - Turbulence closures: turbulence.md
      - Pressure term: pressure.md
      - Stability: stability.md
      - Differences from SPHysics 2.2: upstream-differences.md
      - Regression against SPHysics 2.2: regression.md
  - Results:
      - The eight conditions: conditions.md
      - Ensembles: ensembles.md
      - Virtual instruments: instruments.md
      - 3D: three-d.md
      - Speed against accuracy: tradeoff.md
      - Performance: performance.md
      - Warm starts: warm-starts.md
  - Operations:
      - MPI: parallel.md
      - Reliability: reliability.md
