"""`python -m dolly`: the `dolly` command."""

from dolly.cli import main

raise SystemExit(main())
