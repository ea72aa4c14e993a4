"""``python -m stlverify.cli``: the same command as the ``stlverify`` script."""

import sys

from stlverify.cli import main

if __name__ == "__main__":  # importing the module (doc tools, walkers) runs nothing
    sys.exit(main())
