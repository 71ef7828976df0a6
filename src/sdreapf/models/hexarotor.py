r"""Fully actuated hexarotor with fixed tilted rotors (the paper's Section III-B).

State (n = 12) and input (m = 6), SI units:

.. math::

    x = [\xi_1, \xi_2, \upsilon_1, \upsilon_2]
      = [x, y, z, \phi, \theta, \psi, u, v, w, p, q, r], \qquad
    u = [F_B, \tau_B] \in \mathbb{R}^6 ,

with z up, :math:`R = R_z(\psi) R_y(\theta) R_x(\phi)` (body to world) and
:math:`\dot\xi_2 = T(\xi_2)\,\upsilon_2`, :math:`T = W^{-1}`,
:math:`W = [[1, 0, -s_\theta], [0, c_\phi, c_\theta s_\phi], [0, -s_\phi, c_\theta c_\phi]]`.

Two plants, one design model:

* :class:`HexarotorHover` is the paper's hover model and its SDC design model
  (``docs/paper.md``, section 3):

  .. math::

      \dot\xi_1 = R\upsilon_1,\quad \dot\xi_2 = T\upsilon_2,\quad
      \dot\upsilon_1 = \tfrac1m (R F_B - m g e_3 - D\upsilon_1),\quad
      \dot\upsilon_2 = J^{-1}(\tau_B - C(\xi_2, \dot\xi_2)\upsilon_2),

  with :math:`J = W^\top I W` and :math:`C` its Christoffel Coriolis matrix. SDC blocks:
  ``A[0:3, 6:9] = R``, ``A[3:6, 9:12] = T``, ``A[6:9, 6:9] = -D/m``, ``A[9:12, 9:12] = -J^{-1} C``;
  ``B[6:9, 0:3] = R/m``, ``B[9:12, 3:6] = J^{-1}``. Gravity is cancelled by the feed-forward
  :math:`F_{ff} = m g R^\top e_3` (the paper prints it with the wrong sign). The SDRE force acts
  in the body frame through ``B``, so the paper's extra :math:`R^\top` is not applied.
* :class:`HexarotorRigidBody` is the Newton-Euler rigid body (body velocity, body rates,
  gyroscopic term): :math:`\dot\xi_1 = R\upsilon_1`, :math:`\dot\xi_2 = T\upsilon_2`,
  :math:`\dot\upsilon_1 = F_B/m - g R^\top e_3 - \upsilon_2\times\upsilon_1
  - R^\top D R\,\upsilon_1/m`, :math:`\dot\upsilon_2 = I^{-1}(\tau_B - \upsilon_2 \times I\upsilon_2)`.

How far the two agree (``f`` of each, same state and input):

* Hover equilibrium, any attitude: at rest (:math:`\upsilon_1 = \upsilon_2 = 0`) with the
  feed-forward :math:`F_B = m g R^\top e_3`, :math:`\tau_B = 0` both give :math:`\dot x = 0`.
* Response to a force: the hover model's force block is :math:`\partial\dot\upsilon_1/\partial F_B
  = R/m` (its :math:`\dot\upsilon_1` is a world-frame acceleration), the rigid body's is
  :math:`I_3/m` (a body-frame one). They coincide only where :math:`R = I`: at level attitude
  (:math:`\phi = \theta = 0`) :math:`R = R_z(\psi)`, so only at zero yaw. At a yaw of 0.5 rad a
  unit force perturbation already changes :math:`\dot\upsilon_1` by about 0.4 m/s^2.
* Response to a torque: :math:`J = W^\top I W = I` where :math:`\phi = \theta = 0` and the Coriolis
  terms vanish at zero rates, so at rest and level both give :math:`\dot\upsilon_2 = I^{-1}\tau_B`
  at any yaw; with roll or pitch they differ.
* At zero attitude and zero body rates the two ``f`` are equal for any body velocity and input
  (with a diagonal drag, :math:`R^\top D R = D` there); this is what the tests compare. Away from
  it they are different models (transport term :math:`\upsilon_2\times\upsilon_1`, gyroscopic
  term, :math:`J` against :math:`I`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from types import MappingProxyType
from typing import Any, ClassVar, cast, final

import numpy as np

from .. import accel
from ..errors import InputError
from . import hexarotor_kernels
from .actuators import Actuation, ActuatorModel, ActuatorSettings, SensorNoise, WeightedAllocator
from .base import Array, ModelCapabilities, OutputMap, Plant, SDCModel, StateGroup, christoffel_coriolis
from .compiled import BoundKernels
from .geometry import Geometry, SphereAtPoint
from .kind import Drawing, PointReader, ReferencePoint, RobotKind, TeamPointReader, TeamPoints
from .kinematics import PointDynamics
from .mechanical import InverseDynamicsBlocks, inverse_dynamics_blocks
from .mechanism import Inertia, Mechanism
from .params import dataclass_params, split_options

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
INPUT_NAMES = ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z")
STATE_GROUPS = (
    StateGroup("position", (0, 1, 2), "m"),
    StateGroup("attitude", (3, 4, 5), "rad"),
    StateGroup("velocity", (6, 7, 8), "m/s"),
    StateGroup("body rate", (9, 10, 11), "rad/s"),
)
E3 = np.array([0.0, 0.0, 1.0])


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise InputError(name, value, "must be a finite number > 0")


@dataclass(frozen=True, slots=True)
class HexarotorParams:
    """Physical parameters of a tilted-rotor hexarotor. Defaults are the paper's values.

    ==========================  ==================  =====================================
    attribute                   unit                source
    ==========================  ==================  =====================================
    mass_kg                     kg                  paper: 1.2
    drag_kg_per_s               kg/s (x, y, z)      paper: 0.25 each
    inertia_kg_m2               kg m^2 (xx, yy, zz) paper: 7e-3, 7.3e-3, 3.3e-3
    arm_length_m                m                   paper: 0.2
    propeller_radius_m          m                   paper: 0.125
    gravity_m_s2                m/s^2               9.81
    tilt_deg                    deg                 assumption: 20 (alternating cant)
    yaw_moment_coefficient_m    m                   assumption: 0.02 (drag torque / thrust)
    ==========================  ==================  =====================================
    """

    mass_kg: float = 1.2
    drag_kg_per_s: tuple[float, float, float] = (0.25, 0.25, 0.25)
    inertia_kg_m2: tuple[float, float, float] = (7e-3, 7.3e-3, 3.3e-3)
    arm_length_m: float = 0.2
    propeller_radius_m: float = 0.125
    gravity_m_s2: float = 9.81
    tilt_deg: float = 20.0
    yaw_moment_coefficient_m: float = 0.02

    def __post_init__(self) -> None:
        for name in ("mass_kg", "arm_length_m", "propeller_radius_m", "gravity_m_s2", "yaw_moment_coefficient_m"):
            _positive(name, getattr(self, name))
        for name in ("drag_kg_per_s", "inertia_kg_m2"):
            values = getattr(self, name)
            if len(values) != 3:
                raise InputError(name, values, "must have 3 entries")
            for i, v in enumerate(values):
                if name == "drag_kg_per_s":
                    if not (math.isfinite(v) and v >= 0):
                        raise InputError(f"{name}[{i}]", v, "must be finite and >= 0")
                else:
                    _positive(f"{name}[{i}]", v)
        if not (math.isfinite(self.tilt_deg) and 0 < self.tilt_deg < 90):
            raise InputError("tilt_deg", self.tilt_deg, "must be in (0, 90) degrees")

    @property
    def collision_radius_m(self) -> float:
        """Radius of the sphere that contains the vehicle: arm plus propeller radius."""
        return self.arm_length_m + self.propeller_radius_m


def rotation_zyx(eta: Array) -> Array:
    """Body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi), shape (3, 3)."""
    cph, sph = math.cos(eta[0]), math.sin(eta[0])
    cth, sth = math.cos(eta[1]), math.sin(eta[1])
    cps, sps = math.cos(eta[2]), math.sin(eta[2])
    return np.array(
        [
            [cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
            [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
            [-sth, cth * sph, cth * cph],
        ]
    )


def euler_rate_map(eta: Array) -> tuple[Array, Array]:
    """Return (W, T) with body rates = W(eta) eta_dot and eta_dot = T(eta) body rates.

    Singular at theta = +-90 deg.
    """
    cph, sph = math.cos(eta[0]), math.sin(eta[0])
    cth, sth = math.cos(eta[1]), math.sin(eta[1])
    W = np.array([[1.0, 0.0, -sth], [0.0, cph, cth * sph], [0.0, -sph, cth * cph]])
    T = np.array([[1.0, sph * sth / cth, cph * sth / cth], [0.0, cph, -sph], [0.0, sph / cth, cph / cth]])
    return W, T


def euler_inertia(eta: Array, inertia: Array) -> tuple[Array, Array]:
    """Return J(eta) = W' I W, shape (3, 3), and dJ/deta, shape (3, 3, 3)."""
    cph, sph = math.cos(eta[0]), math.sin(eta[0])
    cth, sth = math.cos(eta[1]), math.sin(eta[1])
    W, _ = euler_rate_map(eta)
    dW = np.zeros((3, 3, 3))
    dW[0] = [[0.0, 0.0, 0.0], [0.0, -sph, cth * cph], [0.0, -cph, -cth * sph]]
    dW[1] = [[0.0, 0.0, -cth], [0.0, 0.0, -sth * sph], [0.0, 0.0, -sth * cph]]
    IW = inertia[:, None] * W
    J = W.T @ IW
    dJ = np.empty((3, 3, 3))
    for k in range(3):
        half = dW[k].T @ IW
        dJ[k] = half + half.T
    return J, dJ


@dataclass(frozen=True)
class _HexarotorLayout(ModelCapabilities):
    """What both hexarotor models share: parameters, the state and input layout, the CoM point."""

    params: HexarotorParams = field(default_factory=HexarotorParams)
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    input_units: ClassVar[tuple[str, ...]] = ("N", "N", "N", "N m", "N m", "N m")  # body force and torque (kind.input_units_of)
    state_groups: tuple[StateGroup, ...] = STATE_GROUPS

    def collision_point(self, x: Array) -> Array:
        """Centre of mass, (3,), m."""
        return x[0:3]


@final
@dataclass(frozen=True)
class HexarotorHover(_HexarotorLayout):
    """The paper's hover model: SDC design model and, in the paper's simulations, the plant."""

    compiled: bool = True
    """Use the compiled kernels of :mod:`.hexarotor_kernels` when numba is available (same
    formulas; False forces this class's numpy reference code)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_inertia", np.array(self.params.inertia_kg_m2, dtype=float))
        object.__setattr__(self, "_drag", np.array(self.params.drag_kg_per_s, dtype=float))
        p = self.params
        kernel_params = hexarotor_kernels.PARAMETERS.vector(
            mass_kg=p.mass_kg, gravity_m_s2=p.gravity_m_s2, drag_kg_per_s=p.drag_kg_per_s, inertia_kg_m2=p.inertia_kg_m2
        )
        object.__setattr__(self, "_kernels", hexarotor_kernels.HOVER.bind(kernel_params) if (self.compiled and accel.AVAILABLE) else None)

    @property
    def uses_compiled_kernels(self) -> bool:
        """Whether sdc, f and compiled_rk4 run the compiled kernels."""
        return self._kernels is not None  # type: ignore[attr-defined]

    @property
    def compiled_kernels(self) -> BoundKernels | None:
        """The compiled kernels (:data:`.hexarotor_kernels.HOVER`) with this model's parameters; None without numba or with ``compiled=False``."""
        return self._kernels  # type: ignore[attr-defined]

    def with_compiled(self, enabled: bool) -> HexarotorHover:
        """The same model with its compiled kernels switched on (``enabled``, when numba is available) or off."""
        return replace(self, compiled=enabled)

    def _rotational(self, x: Array) -> tuple[Array, InverseDynamicsBlocks]:
        # J(eta) omega' + C omega = tau_B: the same M, C -> (M^-1, -M^-1 C) blocks as any mechanical model
        eta, omega = x[3:6], x[9:12]
        _, T = euler_rate_map(eta)
        J, dJ = euler_inertia(eta, self._inertia)  # type: ignore[attr-defined]
        return T, inverse_dynamics_blocks(J, christoffel_coriolis(dJ, T @ omega))

    sdc_blocks = (((0, 1, 2, 6, 7, 8), (0, 1, 2)), ((3, 4, 5, 9, 10, 11), (3, 4, 5)))
    """Translation and rotation do not couple through A or B; with diagonal weights the CARE
    splits into these (states, inputs) blocks (a hint for block solvers, which verify it)."""

    def sdc(self, x: Array) -> tuple[Array, Array]:
        """Return (A(x), B(x)), (12, 12) and (12, 6), evaluating the rotational terms once."""
        if self._kernels is not None:  # type: ignore[attr-defined]
            return self._kernels.sdc(x)  # type: ignore[attr-defined]
        T, rot = self._rotational(x)
        R = rotation_zyx(x[3:6])
        A = np.zeros((12, 12))
        A[0:3, 6:9] = R
        A[3:6, 9:12] = T
        A[6:9, 6:9] = np.diag(-self._drag / self.params.mass_kg)  # type: ignore[attr-defined]
        A[9:12, 9:12] = rot.minus_Minv_C
        B = np.zeros((12, 6))
        B[6:9, 0:3] = R / self.params.mass_kg
        B[9:12, 3:6] = rot.M_inv
        return A, B

    def A(self, x: Array) -> Array:
        """SDC state matrix, (12, 12)."""
        return self.sdc(x)[0]

    def B(self, x: Array) -> Array:
        """SDC input matrix, (12, 6)."""
        return self.sdc(x)[1]

    def feedforward(self, x: Array) -> Array:
        """Gravity compensation u_ff = [m g R' e3, 0], (6,)."""
        # R' e3 is the last row of rotation_zyx: [-s_theta, c_theta s_phi, c_theta c_phi].
        mg = self.params.mass_kg * self.params.gravity_m_s2
        cth = math.cos(x[4])
        return np.array([mg * -math.sin(x[4]), mg * (cth * math.sin(x[3])), mg * (cth * math.cos(x[3])), 0.0, 0.0, 0.0])

    def f(self, x: Array, u: Array) -> Array:
        """Hover-model dynamics, (12,)."""
        if self._kernels is not None:  # type: ignore[attr-defined]
            return self._kernels.f(x, u)  # type: ignore[attr-defined]
        A, B = self.sdc(x)
        xdot = A @ x + B @ u
        xdot[8] -= self.params.gravity_m_s2
        return xdot


@final
@dataclass(frozen=True)
class HexarotorRigidBody(_HexarotorLayout):
    """Newton-Euler rigid-body plant with body-frame velocity and body rates."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_inertia", np.array(self.params.inertia_kg_m2, dtype=float))
        object.__setattr__(self, "_drag", np.diag(self.params.drag_kg_per_s))

    def f(self, x: Array, u: Array) -> Array:
        """Rigid-body dynamics, (12,)."""
        m, g = self.params.mass_kg, self.params.gravity_m_s2
        R = rotation_zyx(x[3:6])
        _, T = euler_rate_map(x[3:6])
        v, omega = x[6:9], x[9:12]
        inertia = self._inertia  # type: ignore[attr-defined]
        xdot = np.empty(12)
        xdot[0:3] = R @ v
        xdot[3:6] = T @ omega
        xdot[6:9] = u[0:3] / m - g * R[2, :] - np.cross(omega, v) - R.T @ self._drag @ R @ v / m  # type: ignore[attr-defined]
        xdot[9:12] = (u[3:6] - np.cross(omega, inertia * omega)) / inertia
        return xdot


@final
@dataclass(frozen=True)
class RotorAllocation:
    r"""Fixed-tilt star allocation: rotor thrusts :math:`f \in \mathbb{R}^6` (N) to the wrench.

    **Assumption** (not in the paper): arms at 60 deg spacing starting on +x, rotor i canted by
    :math:`(-1)^i\alpha` about its arm, spinning with sign :math:`(-1)^i`, yaw drag torque
    :math:`\kappa f_i` along the thrust axis. Then :math:`[F_B; \tau_B] = M_{alloc} f` with
    column i equal to :math:`[n_i; r_i \times n_i + \sigma_i \kappa n_i]`.
    """

    params: HexarotorParams = field(default_factory=HexarotorParams)
    output_names: tuple[str, ...] = tuple(f"thrust_{i + 1}" for i in range(6))

    def __post_init__(self) -> None:
        p = self.params
        alpha = math.radians(p.tilt_deg)
        M = np.zeros((6, 6))
        for i in range(6):
            angle = i * math.pi / 3
            cant = alpha if i % 2 == 0 else -alpha
            spin = 1.0 if i % 2 == 0 else -1.0
            n_i = np.array([math.sin(cant) * math.sin(angle), -math.sin(cant) * math.cos(angle), math.cos(cant)])
            r_i = p.arm_length_m * np.array([math.cos(angle), math.sin(angle), 0.0])
            M[0:3, i] = n_i
            M[3:6, i] = np.cross(r_i, n_i) + spin * p.yaw_moment_coefficient_m * n_i
        object.__setattr__(self, "matrix", M)
        object.__setattr__(self, "_inverse", np.linalg.inv(M))

    def __call__(self, x: Array, u: Array) -> Array:
        """Per-rotor thrusts (N) that produce the wrench u = [F_B, tau_B]; negative = infeasible."""
        return self._inverse @ u  # type: ignore[attr-defined]


# --- the robot kind ----------------------------------------------------------------------------

HOVER_KINEMATICS = (
    "the hover model's p' = R v1 turns the velocity with the attitude, so a tumbling vehicle's centre accelerates with no force"
    ' behind it (the Newton-Euler plant, plant = "rigid-body", has no such term)'
)
"""Why the hover plant's centre can accelerate beyond what its rotors give (:attr:`.actuators.ActuatorModel.beyond_bound`)."""

NAME = "hexarotor"
"""The model name of scenario files."""

PLANTS = ("hover", "rigid-body")
"""The simulated models a scenario can choose (``plant``): the paper's hover model (default) or the rigid body."""

ARRIVAL_TOLERANCE_M = 0.05
"""The hexarotor has arrived when its centre stays within 5 cm of the goal."""

ROTOR_NAMES = tuple(f"rotor{i + 1}" for i in range(6))
"""The actuators: rotor thrusts (N), in the order of :class:`RotorAllocation`'s columns."""

ROTOR_THRUST_N = (0.0, 8.0)
"""Realistic rotor thrust limits (N, per rotor) for the paper's 1.2 kg vehicle: 6 x 8 N x cos 20 deg = 45 N, thrust to weight 3.8."""

MOTOR_TIME_CONSTANT_S = 0.03
"""Realistic first-order motor lag (s), spinning up and down."""

ACTUATOR_SOURCE = (
    "rotor thrust [0, 8] N per rotor: thrust to weight about 4 for the paper's 1.2 kg vehicle "
    "(MuJoCo Menagerie Skydio X2: 1.3 kg, 0-13 N per rotor, T/W 4.0; Crocoddyl's Borinot hexarotor: 0-10 N per rotor; "
    "PX4 SITL Typhoon H480 hexarotor: 2 kg, 19 N per rotor); "
    "motor lag 30 ms up and down (PX4 SITL Typhoon H480: 12.5 ms up, 25 ms down; Flightmare: 50 ms; RotorPy: 5-72 ms)"
)
"""Where the realistic defaults come from (written with the results; docs/realism.md)."""

ALLOCATION_WEIGHTS = (1.0, 1.0, 1e2, 1e6, 1e6, 1e6)
r"""Row weights :math:`w` of the saturating allocator, one per generalized input [Fx, Fy, Fz, tau_x, tau_y, tau_z], in 1/N and 1/(N m).

Three priorities, given up from the last: the torque (attitude) first, then the thrust along the
body z axis, then the lateral body force. The torque comes first as in the flight stacks: PX4's
control allocation desaturates by giving roll and pitch torque priority over thrust (the vehicle
that loses its attitude loses the direction of all its thrust; PX4 gives yaw up before thrust,
here the three torques are weighted alike, the heading kept too); the body-z thrust before the
lateral force as in fully actuated aerial vehicles with a laterally bounded force (Franchi, Carli,
Bicego, Ryll, IEEE T-RO 34(2), 2018). At [0, 8] N per rotor the airframe pushes sideways with 2-4 N
at hover; with equal force weights, a 300 N sideways demand (body y, at zero torque) would raise the
thrust from 11.8 N to 30 N, a climb at 15 m/s^2, to push 5.5 N instead of 2.1 N. Measured on the
paper's allocation (ratios of 1e4 between torque and z thrust, 1e2 between z thrust and lateral
force): a feasible torque is realized to 1e-8 N m against lateral shortfalls of hundreds of N
(2e-4 N m when the z thrust falls hundreds of N short too), a feasible z thrust to 0.05 N. Larger
ratios would sharpen the priorities at the cost of precision (the lowest priority is resolved to
eps times the weight span squared relative at worst; measured here against a 40-digit solution,
a few micronewtons of rotor thrust).
"""

ALLOCATION = (
    "M^-1 u when every rotor thrust is inside its limits (realized exactly); otherwise the weighted bounded least squares "
    "min ||W (M a - u)|| over the limits (exact active set), W = diag(1, 1, 1e2, 1e6, 1e6, 1e6): torque first, then body-z thrust, then lateral force"
)
"""How the hexarotor's allocator treats a wrench its rotors cannot give (:attr:`ActuatorModel.allocation`)."""


def hover_point_dynamics(params: HexarotorParams, x: Array) -> PointDynamics:
    r"""The centre's :math:`\ddot p = a_0 + B_p u` under the hover model (analytic).

    :math:`\dot p = R\upsilon_1`, :math:`\dot R = R[\upsilon_2]_\times`, so
    :math:`a_0 = R(\upsilon_2\times\upsilon_1) - R(m g e_3 + D\upsilon_1)/m` and
    :math:`B_p = [R R / m,\ 0_{3\times3}]` (the hover model's :math:`\dot\upsilon_1` is a world-frame
    acceleration that :math:`R` rotates once more: the model's own inconsistency, reproduced exactly).
    """
    mass, g = params.mass_kg, params.gravity_m_s2
    drag = np.asarray(params.drag_kg_per_s, dtype=np.float64)
    R = rotation_zyx(x[3:6])
    v1, w = x[6:9], x[9:12]
    # omega x v1 written out: the same arithmetic as np.cross, whose overhead dominated this function
    cross = np.array([w[1] * v1[2] - w[2] * v1[1], w[2] * v1[0] - w[0] * v1[2], w[0] * v1[1] - w[1] * v1[0]])
    a0 = R @ (cross - (drag * v1) / mass)
    a0[:] -= g * R[:, 2]  # R (m g e3) / m = g R e3
    Bp = np.zeros((3, 6))
    Bp[:, 0:3] = R @ R / mass
    return PointDynamics(p=x[0:3].copy(), v=R @ v1, a0=a0, Bp=Bp)


def rigid_body_point_dynamics(params: HexarotorParams, x: Array) -> PointDynamics:
    r"""The centre's :math:`\ddot p = a_0 + B_p u` under the rigid body (analytic): the transport term cancels.

    :math:`\ddot p = R F_B/m - g e_3 - D R\upsilon_1/m`: :math:`a_0 = -g e_3 - D R \upsilon_1/m`,
    :math:`B_p = [R/m,\ 0_{3\times3}]`.
    """
    mass, g = params.mass_kg, params.gravity_m_s2
    drag = np.asarray(params.drag_kg_per_s, dtype=np.float64)
    R = rotation_zyx(x[3:6])
    v1 = x[6:9]
    a0 = -(drag * (R @ v1)) / mass
    a0[2] -= g
    Bp = np.zeros((3, 6))
    Bp[:, 0:3] = R / mass
    return PointDynamics(p=x[0:3].copy(), v=R @ v1, a0=a0, Bp=Bp)


def team_centres(X: Array) -> tuple[Array, Array]:
    """Centres X[:, 0:3] and world velocities R(eta) v1 of hexarotor states X (N, 12): (N, 3) m and (N, 3) m/s (vectorized :func:`rotation_zyx`)."""
    cph, sph = np.cos(X[:, 3]), np.sin(X[:, 3])
    cth, sth = np.cos(X[:, 4]), np.sin(X[:, 4])
    cps, sps = np.cos(X[:, 5]), np.sin(X[:, 5])
    u, v, w = X[:, 6], X[:, 7], X[:, 8]
    out = np.empty((X.shape[0], 3))
    out[:, 0] = cps * cth * u + (cps * sth * sph - sps * cph) * v + (cps * sth * cph + sps * sph) * w
    out[:, 1] = sps * cth * u + (sps * sth * sph + cps * cph) * v + (sps * sth * cph - cps * sph) * w
    out[:, 2] = -sth * u + cth * sph * v + cth * cph * w
    return X[:, 0:3], out


def _newtons(value: float) -> str:
    """A force (or torque) as read by a person: three significant digits, whole units above 100 (322, 35.2, 0.812)."""
    return f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"


def _compiled_hover_point(kernel: Callable[[Array, Array], tuple[Array, Array, Array, Array]], params: Array, x: Array) -> PointDynamics:
    """:func:`hover_point_dynamics` by its compiled twin (:func:`.hexarotor_kernels.hover_point`; its export takes C-contiguous float64 only)."""
    p, v, a0, Bp = kernel(np.ascontiguousarray(x, dtype=np.float64), params)
    return PointDynamics(p=p, v=v, a0=a0, Bp=Bp)


def _hover_reader(design: SDCModel) -> PointReader:
    # the kind's design is the hover model of its own parameters (HexarotorKind.design)
    hover = cast(HexarotorHover, design)
    bound = hover.compiled_kernels
    if bound is None:
        return partial(hover_point_dynamics, hover.params)
    kernel = accel.dispatcher(hexarotor_kernels.HOVER.ahead_of_time("hover_point", hexarotor_kernels.hover_point))
    return partial(_compiled_hover_point, kernel, bound.params)


def _team_reader(design: SDCModel) -> TeamPoints:
    return team_centres


def _hover_team_reader(design: SDCModel) -> TeamPointReader | None:
    # the compiled reader's team twin (hexarotor_kernels.hover_point_team): None when the design's kernels are off, as _hover_reader then reads numpy
    bound = cast(HexarotorHover, design).compiled_kernels
    if bound is None:
        return None
    kernel = accel.dispatcher(hexarotor_kernels.HOVER.ahead_of_time("hover_point_team", hexarotor_kernels.hover_point_team))
    return TeamPointReader(
        kernel, bound.params, hexarotor_kernels.HOVER.state_size, 3, hexarotor_kernels.HOVER_POINT_INPUTS, callee=hexarotor_kernels.hover_point_team
    )


@final
class HexarotorKind(RobotKind):
    """The tilted hexarotor: the hover SDC design, the hover or rigid-body plant, a protective sphere, six rotors.

    Declares its centre as the one reference point (analytic point dynamics of the hover design),
    the state layout, the rotors ``rotor1`` ... ``rotor6`` as its actuators (:class:`RotorAllocation`:
    u = M a, no thrust limits declared: idealized; :meth:`actuators` gives them their realistic
    limits, lag and saturating allocator), the sensors, the wind through the drag, the ORCA hover
    tracker, its drawing and the rigid body as a :class:`~.mechanism.Mechanism` (the plant of an
    independent engine; the hover plant is not it).
    """

    def __init__(self, params: HexarotorParams, plant: str = "hover", rotor_outputs: bool = False) -> None:
        if plant not in PLANTS:
            raise InputError("plant", plant, f"hexarotor plants are {', '.join(PLANTS)}")
        self.params = params
        self._design = HexarotorHover(params)
        self._hover_plant = plant == "hover"  # which drag law the wind enters (wind_inputs)
        self._drag = np.asarray(params.drag_kg_per_s, dtype=np.float64)
        self._plant: Plant = self._design if self._hover_plant else HexarotorRigidBody(params)
        self._rotor_outputs = rotor_outputs

    @staticmethod
    def from_table(params: Mapping[str, Any], plant: str | None) -> HexarotorKind:
        """The kind of a scenario's ``params`` table.

        The table holds :class:`HexarotorParams` fields plus ``rotor_allocation`` (bool, default
        false: record the per-rotor thrusts).
        """
        physical, options = split_options(params, {"rotor_allocation": False})
        if not isinstance(options["rotor_allocation"], bool):
            raise InputError("params.rotor_allocation", options["rotor_allocation"], "must be true or false")
        return HexarotorKind(dataclass_params(HexarotorParams, physical), plant or "hover", options["rotor_allocation"])

    @property
    def label(self) -> str:
        """``"hexarotor"``."""
        return NAME

    @property
    def plant(self) -> Plant:
        """The hover model or the rigid body."""
        return self._plant

    @property
    def design(self) -> SDCModel:
        """The hover model (the paper's)."""
        return self._design

    @property
    def geometry(self) -> Geometry:
        """The protective sphere: arm plus propeller radius (0.325 m with the paper's values)."""
        return SphereAtPoint(self.params.collision_radius_m)

    @cached_property
    def _allocation(self) -> RotorAllocation:
        # made when first needed: a scenario's validation makes a kind per robot only to read its point
        return RotorAllocation(self.params)

    @property
    def outputs(self) -> OutputMap | None:
        """The rotor thrusts when asked for (``rotor_allocation``)."""
        return self._allocation if self._rotor_outputs else None

    @property
    def layout(self) -> Mapping[str, StateGroup]:
        """The slices: position (x, y, z), attitude (phi, theta, psi), velocity (u, v, w: body frame), angular_velocity (p, q, r)."""
        names = ("position", "attitude", "velocity", "angular_velocity")
        units = ("m", "rad", "m/s", "rad/s")
        return MappingProxyType({name: StateGroup(name, tuple(range(3 * k, 3 * k + 3)), unit) for k, (name, unit) in enumerate(zip(names, units, strict=True))})

    @property
    def points(self) -> tuple[ReferencePoint, ...]:
        """The centre, with the hover model's analytic point dynamics, the vectorized team reader and the compiled team point dynamics."""
        return (ReferencePoint("centre", self._plant.collision_point, _hover_reader, _team_reader, _hover_team_reader),)

    @property
    def actuation(self) -> Actuation:
        """Six rotor thrusts ``rotor1`` ... ``rotor6`` (N) through the fixed-tilt allocation; no thrust limits declared (idealized)."""
        return Actuation(ROTOR_NAMES, ("N",) * 6, self._allocation.matrix)  # type: ignore[attr-defined]

    def actuators(self, settings: ActuatorSettings | None = None) -> ActuatorModel:
        """The rotors under the realistic profile: thrusts in :data:`ROTOR_THRUST_N`, lag :data:`MOTOR_TIME_CONSTANT_S`, the saturating allocator.

        ``settings`` overrides the limits (one number or six) and the time constants. The allocator
        is :class:`~.actuators.WeightedAllocator` with :data:`ALLOCATION_WEIGHTS`.

        Raises
        ------
        InputError
            A limit is not finite, an upper limit is <= 0, a lower one above its upper one
            (``realism.actuators.upper`` / ``.lower``), or a time constant is negative or not finite
            (``realism.actuators.time_constant_up_s`` / ``_down_s``).
        """
        chosen = settings if settings is not None else ActuatorSettings()
        lower, upper, lag, source = chosen.over(ROTOR_NAMES, ROTOR_THRUST_N[0], ROTOR_THRUST_N[1], MOTOR_TIME_CONSTANT_S, ACTUATOR_SOURCE)
        mixer = self._allocation.matrix  # type: ignore[attr-defined]
        actuation = Actuation(ROTOR_NAMES, ("N",) * 6, mixer, lower, upper, source)
        # |p''| <= |sum f_i| / m + g for a rigid body driven by its rotors (plus its drag, D |v| / m, small at these speeds)
        bound = float(np.sum(np.maximum(np.abs(lower), np.abs(upper)))) / self.params.mass_kg + self.params.gravity_m_s2
        why = HOVER_KINEMATICS if self._hover_plant else "the rigid body's drag D |v| / m adds to it at speed"
        return ActuatorModel(actuation, lag, WeightedAllocator(mixer, np.array(ALLOCATION_WEIGHTS), lower, upper), ALLOCATION, bound, why)

    @property
    def sensors(self) -> Mapping[str, SensorNoise]:
        """Position 1 mm white; attitude and velocity: random walks of integrated gyroscope and accelerometer noise; rates: gyroscope density (PX4 SITL)."""
        return MappingProxyType(
            {
                "position": SensorNoise(std=1e-3),
                "attitude": SensorNoise(bias_walk=3.4e-4),
                "velocity": SensorNoise(bias_walk=4e-3),
                "angular_velocity": SensorNoise(density=3.4e-4),
            }
        )

    def wind_inputs(self, x: Array, wind_m_s: Array) -> Array:
        r"""The body wrench (6,) by which a wind of world velocity ``wind_m_s`` (3,) m/s changes the drag at state x (N, N m).

        The drag acts on the air-relative velocity. Hover plant: its drag :math:`-D\upsilon_1/m`
        acts on the body velocity (:math:`\dot p = R\upsilon_1`), whose air-relative value is
        :math:`\upsilon_1 - R^\top w`; the extra :math:`D R^\top w/m` enters through
        :math:`B_{6:9,0:3} = R/m`, so :math:`\Delta F_B = R^\top D R^\top w`. Rigid body: its drag
        :math:`-R^\top D R\upsilon_1/m` acts on the world velocity :math:`R\upsilon_1`, whose
        air-relative value is :math:`R\upsilon_1 - w`; the extra :math:`R^\top D w/m` enters as
        :math:`F_B/m`, so :math:`\Delta F_B = R^\top D w`. The drag has no moment: :math:`\Delta\tau_B = 0`.
        """
        Rt = rotation_zyx(x[3:6]).T
        out = np.zeros(6)
        out[0:3] = Rt @ (self._drag * (Rt @ wind_m_s if self._hover_plant else wind_m_s))
        return out

    def describe_demand(self, inputs: Array) -> str | None:
        r"""The peak body force :math:`\max_t \lVert F_B(t) \rVert` of the inputs (T, 6) against the weight; None without a finite row.

        E.g. "peak body force 322 N, 27x its weight (11.8 N)".
        """
        forces = np.asarray(inputs, dtype=np.float64).reshape(-1, 6)[:, 0:3]
        norms = np.linalg.norm(forces, axis=1)
        norms = norms[np.isfinite(norms)]
        if norms.size == 0:
            return None
        peak = float(norms.max())
        weight = self.params.mass_kg * self.params.gravity_m_s2
        ratio = peak / weight
        times = f"{ratio:.0f}" if ratio >= 10 else f"{ratio:.1f}"
        return f"peak body force {_newtons(peak)} N, {times}x its weight ({weight:.3g} N)"

    @property
    def input_units(self) -> tuple[str | None, ...]:
        """N for the forces, N m for the torques."""
        return HexarotorHover.input_units

    @property
    def arrival_tolerance_m(self) -> float:
        """:data:`ARRIVAL_TOLERANCE_M`."""
        return ARRIVAL_TOLERANCE_M

    @property
    def drawing(self) -> Drawing:
        """Six arms with rotor discs, posed by the position and attitude states."""
        p = self.params
        return Drawing(
            "rotorcraft",
            MappingProxyType(
                {
                    "rotors": 6,
                    "arm_length_m": p.arm_length_m,
                    "rotor_radius_m": p.propeller_radius_m,
                    "position": STATE_NAMES[0:3],
                    "attitude": STATE_NAMES[3:6],
                }
            ),
        )

    @property
    def velocity_tracker(self) -> str | None:
        """The hover model's constant-gain LQR velocity tracker of ORCA."""
        return "hexarotor-hover"

    def state_at_point(self, point: Array) -> Array:
        """At rest at ``point`` (level, zero velocities)."""
        x = np.zeros(len(STATE_NAMES))
        x[0:3] = point
        return x

    @property
    def has_state_at_point(self) -> bool:
        """Yes."""
        return True

    @property
    def mechanism(self) -> Mechanism:
        r"""The rigid body (:class:`HexarotorRigidBody`) as a floating base without hinges.

        Base: mass m, centre of mass at the body origin, inertia diag(``inertia_kg_m2``); gravity
        :math:`(0, 0, -g)`; drag D = diag(``drag_kg_per_s``) as the world force :math:`-D R\upsilon`,
        whose body-frame value :math:`-R^\top D R \upsilon` is the rigid body's. Its state and input,
        :math:`[p, \eta, \upsilon, \omega]` and :math:`[F_B, \tau_B]`, are the convention's with k = 0.
        The plant it describes is ``"rigid-body"``, whichever plant this kind simulates.
        """
        p = self.params
        ixx, iyy, izz = (float(i) for i in p.inertia_kg_m2)
        base = Inertia(float(p.mass_kg), (0.0, 0.0, 0.0), ((ixx, 0.0, 0.0), (0.0, iyy, 0.0), (0.0, 0.0, izz)))
        dx, dy, dz = (float(d) for d in p.drag_kg_per_s)
        return Mechanism(True, (), base, (0.0, 0.0, -float(p.gravity_m_s2)), (dx, dy, dz), "rigid-body")

    @property
    def plant_is_mechanism(self) -> bool:
        """True for the rigid-body plant, False for the hover plant (another model: the module docstring)."""
        return not self._hover_plant
