"""``python -m app`` runs the ``teachlab`` command."""

from app.cli import main

raise SystemExit(main())
