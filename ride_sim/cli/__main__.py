"""``python -m ride_sim.cli``: the ``ride-sim`` command."""

import sys

from ride_sim.cli import main

sys.exit(main())
