"""Classical baselines behind the SB3 policy interface.

``armbench.baselines.make(name, env, **design_kwargs)`` designs a controller for an env and
returns an object with SB3's ``predict``; the pure design functions live in
:mod:`armbench.baselines.design` (and the H-infinity modules). ``register(name, factory)`` and
the ``armbench.controllers`` entry-point group add user and third-party controllers; the
controller contract is documented in :mod:`armbench.baselines.catalog`.
"""

from armbench.baselines.catalog import (
    ENTRY_POINT_GROUP,
    PluginWarning,
    Registration,
    available,
    catalog,
    lookup,
    make,
    register,
    reload_plugins,
    unregister,
)
from armbench.baselines.protocol import ControllerPolicy, ObservationMap, Policy
from armbench.baselines.targets import ControllerSpecError
from armbench.errors import (
    ControllerDivergedError,
    DesignError,
    SynthesisError,
    SynthesisTimeout,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "ControllerDivergedError",
    "ControllerPolicy",
    "ControllerSpecError",
    "DesignError",
    "ObservationMap",
    "PluginWarning",
    "Policy",
    "Registration",
    "SynthesisError",
    "SynthesisTimeout",
    "available",
    "catalog",
    "lookup",
    "make",
    "register",
    "reload_plugins",
    "unregister",
]
