"""``python -m label_volumes`` is the same as the ``label-volumes`` command."""

from .cli import main

raise SystemExit(main())
