format: jb-book
root: intro
chapters:
  - file: occupation-measures
  - file: piecewise
  - file: certificates
  - file: barriers
  - file: f16-model
  - file: f16-case1
  - file: f16-case2
  - file: f16-case3
  - file: f16-cases
  - file: performance
  - file: splitting
  - file: reproducing
  - file: reference/index
    sections:
      - file: problem-file
      - file: reference/certificate-format
      - file: reference/certificate-kinds
      - file: reference/limits
      - file: reference/ci
      - file: reference/f16-model
      - file: reference/splitting
      - file: reference/names
