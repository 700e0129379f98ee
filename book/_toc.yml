format: jb-book
root: intro
chapters:
  - file: occupation-measures
  - file: piecewise
  - file: certificates
  - file: barriers
  - file: f16-model
  - file: f16-case1
  - file: performance
  - file: reproducing
