"""The slots of the time loop's small records, by name: the guards' references ``guard``, the stop
report ``status`` and the quantities a stop names (indices into
:data:`prism.integrate.leapfrog.QUANTITY_NAMES`).

Module-level integers are compile-time constants in Numba: ``guard[GUARD_CROSSING]`` compiles to
``guard[4]``.
"""
from __future__ import annotations

# ----------------------------------------------------------------------------- guard (5,): the guards' references
GUARD_E0 = 0            #: E(0) of the energy balance [J]
GUARD_SCALE = 1         #: the scene's energy scale [J] (kinetic, elastic and the gravity range at the start)
GUARD_GRAVITY0 = 2      #: gravity potential U_g(0) at the start [J]
GUARD_BALANCE = 3       #: the balance fraction: |E − E(0)| above it × the reference stops the run
GUARD_CROSSING = 4      #: the core-crossing fraction of the smaller rounding radius (inf: off)
GUARD_SLOTS = 5

# ----------------------------------------------------------------------------- status (4,): why the loop stopped
STATUS_CODE = 0         #: STATUS_OK, STATUS_NONFINITE, … (prism.integrate.leapfrog)
STATUS_STEP = 1         #: the step at which it stopped
STATUS_NODE = 2         #: the node it names (the candidate row for STATUS_CROSSING)
STATUS_QUANTITY = 3     #: the quantity it names (QUANTITY_*)
STATUS_SLOTS = 4

# ----------------------------------------------------------------------------- quantities (indices of QUANTITY_NAMES)
QUANTITY_POSITION = 0
QUANTITY_VELOCITY = 1
QUANTITY_ANGULAR_MOMENTUM = 2
QUANTITY_ENERGY = 3
QUANTITY_BALANCE = 4
QUANTITY_CROSSING = 5
