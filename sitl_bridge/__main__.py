"""``python -m sitl_bridge`` runs the SITL command line."""

from sitl_bridge.cli import main

raise SystemExit(main())
