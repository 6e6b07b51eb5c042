"""How long OpenMP threads spin while they wait, set before torch loads libgomp.

libgomp's threads spin up to 300,000 times before they sleep. Where other processes hold the
cores, every parallel op of a training step then waits for a descheduled thread. With 10,000
spins a training step (8 pairs of 512 points, 2 threads) took 0.75 s idle, as with the default
(0.79 s), and 2.4 s beside a second such job, against 6.1 s with the default; passive waiting
(``OMP_WAIT_POLICY=PASSIVE``) gave 1.6 s there but 1.2 s idle (``docs/benchmarks.md``,
"Contention"). The entry points import this module before torch; a value already in the
environment wins.
"""

import os

SPIN_COUNT = "10000"
os.environ.setdefault("GOMP_SPINCOUNT", SPIN_COUNT)
