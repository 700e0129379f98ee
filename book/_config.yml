# sosvv book: Jupyter Book 1 (Sphinx), built offline.
# Build with book/build.sh (clean + strict build + post-build HTML check).
title: "sosvv: value functions, moments and certificates"
author: sosvv developers
copyright: "2026"
only_build_toc_files: true

execute:
  # The chapters are cheap (small orders; long solves are loaded from
  # certificates/valid/ and verified in the chapter), so every build runs them:
  # jupyter-cache keys on the code cells only and would reuse stale outputs
  # after the package changes.
  execute_notebooks: force
  raise_on_error: true
  timeout: 300
  allow_errors: false
  stderr_output: show

parse:
  myst_enable_extensions: [dollarmath, amsmath, colon_fence]

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  home_page_in_navbar: true

launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  colab_url: ""
  thebe: false

sphinx:
  extra_extensions: [sphinx-mathjax-offline]
  config:
    nb_render_markdown_format: myst
    smartquotes: false          # keep "--" in file names (malformed--nan.json) as typed
    html_show_copyright: false
    suppress_warnings: []
