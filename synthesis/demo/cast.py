"""Who performs in the demo database: the actors' names and body scales.

Apart from :mod:`synthesis.demo_actor` (which re-exports them) so the command line can offer
the names without loading the generator (SciPy's interpolation, a second of start-up).
"""

from __future__ import annotations

__all__ = ["ACTOR", "ACTORS"]

ACTOR = "demo"
# Body scale of each demo actor (1.0 = the documented 175 cm skeleton). A second, smaller
# actor with its own random stream lets the paper's study 1 mix actors in every set.
ACTORS = {"demo": 1.0, "demo-b": 0.92}
