"""Fluid-particle forces, one module per law; :mod:`.kernel` evaluates the scene's selection.

Scene names (``coupling.forces``): ``drag:<law>`` with law one of :data:`kernel.DRAG_LAWS`,
``pressure-gradient``, ``buoyancy``, ``saffman``, ``magnus``, ``rotational-drag``.
"""

from .kernel import BUOY, DRAG, DRAG_LAWS, GRADP, MAGNUS, MODEL_B, N_FLAGS, SAFFMAN, TORQUE

FORCES = {"pressure-gradient": GRADP, "buoyancy": BUOY, "saffman": SAFFMAN, "magnus": MAGNUS,
          "rotational-drag": TORQUE}


def names() -> list[str]:
    return [f"drag:{k}" for k in DRAG_LAWS if k != "none"] + sorted(FORCES)
