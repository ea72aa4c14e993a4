"""``python -m stlverify``: the same command as the ``stlverify`` script."""

import sys

from stlverify.cli import main

sys.exit(main())
