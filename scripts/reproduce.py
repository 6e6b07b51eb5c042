"""Run the reproduction study and write docs/results.md (see multibody.reproduce.cli).

    python scripts/reproduce.py --size small      # = make reproduce-small (~90 min, 2 cores)
    python scripts/reproduce.py --size full       # = make reproduce
"""

import sys

from multibody.reproduce.cli import main

if __name__ == "__main__":
    sys.exit(main())
