"""``python -m multibody.viz``: see :mod:`multibody.viz.cli`."""

from multibody.viz.cli import main

main()
