"""Declarative vehicle + seated-human models: YAML description -> M, C, K and a state space.

One schema describes every model ride_sim ships (see ``config/models/`` and the README):

``bodies``
    ``name: {mass_kg: m}`` is a point mass with one vertical DOF ``name.z``. Adding
    ``pitch_inertia_kg_m2`` (and ``roll_inertia_kg_m2``) makes it a rigid body with DOFs
    ``name.pitch`` (and ``name.roll``); its reference point is its centre of gravity.
``contacts``
    ``name: {x_m, y_m}``: tyre contact points, where the road displacement enters.
``links``
    ``name: {lower: POINT, upper: POINT, stiffness_n_m, damping_n_s_m, kind}``: a linear
    spring and viscous damper in parallel. A POINT is a body name (its reference point), a
    mapping ``{body: name, x_m: .., y_m: ..}`` (an offset point on a rigid body) or
    ``road.<contact>``. ``kind`` is ``tyre`` (lower end on a road contact), ``suspension``,
    ``seat``, ``human`` or ``other``; a link may carry a ``bump_stop``.
``actuators``
    ``name: {lower: POINT, upper: POINT, force_limit_n, rate_limit_n_s, dynamics}``: a force between
    two points, positive pushing them apart (upper up, lower down). The limits act on the command.
    ``dynamics`` (default ``ideal``: the command acts at once) puts a lag between the commanded and
    the applied force, as states of the model (so of the exact ZOH plant): a preset
    (``hydraulic``, ``electromagnetic``: :data:`ACTUATOR_PRESETS`) or ``{type: first_order,
    time_constant_s}`` or ``{type: second_order, bandwidth_hz, damping_ratio}``. Then
    ``actuator.<name>.force`` is the applied force (a state), ``actuator.<name>.command`` the
    command, and a second-order lag adds ``actuator.<name>.force_rate``. ``semi_active`` (a
    preset, ``cdc`` or ``mr``: :data:`SEMI_ACTIVE_PRESETS`, or ``{c_min_n_s_m, c_max_n_s_m,
    response_time_s}``) makes the actuator a controllable damper, F = -c(t) * stroke rate: the
    linear model (controller design, stability) still sees a force input, and the plant
    realises the nearest force the damper can give (:class:`ride_sim.core.plant.Plant`).
``outputs``
    ``name: {point: POINT}``: an extra named point whose displacement, velocity and
    acceleration are outputs (for example the floor under the seat).
``parameters``
    ``name: value``: numbers that ``"${name}"`` strings anywhere else refer to (the seat
    position of the half car, for example). ``include`` lists part files merged in first.

Kinematics (small angles): a point at (x, y) on a rigid body moves by z + x*pitch + y*roll,
x positive forward, y positive left, pitch positive nose-up, roll positive left side up.

States are deviations from static equilibrium under gravity: x = [q, dq/dt]. Inputs are
``road.<contact>.z`` (m), ``road.<contact>.vz`` (m/s) and ``actuator.<name>.force`` (N). Output
names are listed by :attr:`Model.output_names`; see :func:`output_names_doc`.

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
