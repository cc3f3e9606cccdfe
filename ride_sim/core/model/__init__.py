"""Declarative vehicle + seated-human models: YAML description -> M, C, K and a state space.

One schema (bodies, contacts, links, actuators, outputs, parameters) describes every model
ride_sim ships (``config/models/``): docs/MODELS.md, "The model file schema". States are
deviations from static equilibrium under gravity, x = [q, dq/dt] (and actuator lag states).
Inputs are ``road.<contact>.z`` (m), ``road.<contact>.vz`` (m/s) and ``actuator.<name>.force``
(N); the outputs are :attr:`Model.output_names` (see :func:`output_names_doc`).

The package: :mod:`~ride_sim.core.model.schema` (the description objects),
:mod:`~ride_sim.core.model.loading` (YAML to a model: includes, parameters, overrides, checks),
:mod:`~ride_sim.core.model.assembly` (the assembled :class:`Model`: M, K, C, statics, modes) and
:mod:`~ride_sim.core.model.statespace` (its continuous state space and outputs, per mode).
"""

from ride_sim.core.model.assembly import Kinematics, Model
from ride_sim.core.model.loading import apply_overrides, build_model, load_model, shipped_models
from ride_sim.core.model.schema import (
    ACTUATOR_PRESETS,
    BODY_GROUPS,
    DYNAMICS_KINDS,
    ELECTROMAGNETIC_BANDWIDTH_HZ,
    GRAVITY_M_S2,
    LINK_KINDS,
    OPTIONAL_ACTUATOR_KEYS,
    PLAUSIBLE_RANGES,
    SEMI_ACTIVE_PRESETS,
    Actuator,
    ActuatorDynamics,
    Body,
    BumpStop,
    Link,
    Matrices,
    Mode,
    Point,
    SemiActive,
)
from ride_sim.core.model.statespace import output_names_doc

__all__ = [
    "ACTUATOR_PRESETS",
    "BODY_GROUPS",
    "DYNAMICS_KINDS",
    "ELECTROMAGNETIC_BANDWIDTH_HZ",
    "GRAVITY_M_S2",
    "LINK_KINDS",
    "OPTIONAL_ACTUATOR_KEYS",
    "PLAUSIBLE_RANGES",
    "SEMI_ACTIVE_PRESETS",
    "Actuator",
    "ActuatorDynamics",
    "Body",
    "BumpStop",
    "Kinematics",
    "Link",
    "Matrices",
    "Mode",
    "Model",
    "Point",
    "SemiActive",
    "apply_overrides",
    "build_model",
    "load_model",
    "output_names_doc",
    "shipped_models",
]
