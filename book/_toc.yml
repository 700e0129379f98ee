format: jb-book
root: intro
chapters:
  - file: occupation-measures
  - file: piecewise
  - file: certificates
  - file: reproducing
