"""``python -m warp_impact``: the same command line as ``warp-impact``."""

from .cli import main

raise SystemExit(main())
