"""``python -m tableclean`` runs the command line."""

from tableclean.cli import main

raise SystemExit(main())
