"""``python -m groundtune`` runs the command line."""

from groundtune.cli import main

raise SystemExit(main())
