# sosvv book: Jupyter Book 1 (Sphinx), built offline.
# Build with book/build.sh (clean + strict build + post-build HTML check).
title: "sosvv: value functions, moments and certificates"
author: sosvv developers
copyright: "2026"
only_build_toc_files: true

execute:
  # Executed through jupyter-cache (book/_build/.jupyter_cache). jupyter-cache
  # matches a chapter by its code cells only, so book/build.sh keys the whole
  # cache on the package, the certificates and data, book's helpers and the
  # environment (book/cache_key.py) and empties it when that key changes: no
  # output is reused after the package changes. Build with book/build.sh,
  # never with a bare `jupyter-book build` (that would not check the key).
  # Long solves are not run: the chapters load their committed certificates
  # from certificates/valid/ and verify them.
  execute_notebooks: cache
  raise_on_error: true
  # per cell, in seconds: a guard against a hung kernel, not a speed test. The
  # longest cell (reproducing's `sosvv regenerate --check`, which re-solves the
  # small entries) takes a few minutes on a quiet 2-core machine and ran past
  # 600 s with three CI runs side by side (Dec 18 2026); BOOK_TIMEOUT (build.sh)
  # bounds the whole build
  timeout: 1500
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
