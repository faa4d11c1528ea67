"""``python -m vcsim.cli``: the ``vcsim`` command."""

import sys

from vcsim.cli import main

sys.exit(main())
