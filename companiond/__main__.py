"""Allow ``python -m companiond``."""

from companiond.cli import main

raise SystemExit(main())
