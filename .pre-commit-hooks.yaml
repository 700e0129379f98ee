# pre-commit hook: re-check every certificate file a commit touches.
#   repos:
#     - repo: https://github.com/OWNER/sosvv
#       rev: <tag or commit>
#       hooks:
#         - id: sosvv-verify
# Change `files` in your own config if your certificates live elsewhere.
- id: sosvv-verify
  name: sosvv verify (certificate files)
  description: Re-check sosvv certificate files with the independent checker (levels A and B).
  entry: sosvv verify --level A,B
  language: python
  files: '^certificates/(?!invalid/).*\.json$'
  exclude: '(^|/)lock\.json$'
  require_serial: true
