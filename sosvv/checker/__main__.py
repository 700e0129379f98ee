"""``python -m sosvv.checker FILE_OR_DIR...``: the same as ``sosvv verify``."""

from .cli import main

raise SystemExit(main())
