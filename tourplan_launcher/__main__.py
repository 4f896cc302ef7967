"""``python -m tourplan_launcher ...``: the ``tourplan`` command."""

import sys

from tourplan_launcher import main

sys.exit(main())
