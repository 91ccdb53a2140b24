"""tableclean: teach a robot to clean a table from demonstrations.

The subpackages follow the repository folders (see the README's folder map):

- :mod:`tableclean.robots`: iCub and KUKA LWR4+ models behind one interface.
- :mod:`tableclean.vision`: camera model, virtual bird's-eye camera, G correction.
- :mod:`tableclean.learning`: GMM/GMR, DMPs and the torch planners.
- :mod:`tableclean.control`: QP task-space control with placo.
- :mod:`tableclean.sim`: the simulated table world.
"""

from tableclean.errors import TableCleanError

__version__ = "0.1.0"

__all__ = ["TableCleanError", "__version__"]
