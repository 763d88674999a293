"""``python -m sim_backend``: the simulator backend process (``eva sim`` runs the same)."""

from eva_missions.exit_status import leaving_process
from sim_backend.main import main

raise SystemExit(leaving_process(main()))
