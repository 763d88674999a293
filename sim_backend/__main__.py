"""``python -m sim_backend``: the simulator backend process (``eva sim`` runs the same)."""

from sim_backend.main import main

raise SystemExit(main())
