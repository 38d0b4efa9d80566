"""Type stubs of the compiled module. Shapes: ``nv`` the model's independent coordinates, ``N`` a batch size.
Every per-state algorithm takes one state ``(nv,)`` or a batch ``(N, nv)`` (computed on every core, GIL released)
and returns float64 arrays; units are SI (rad or m, rad/s, N m or N, kg m^2)."""

from os import PathLike
from typing import Any, Mapping, Sequence, Union

import numpy as np
import numpy.typing as npt

ArrayLike = Union[npt.ArrayLike, Sequence[float]]
F64 = npt.NDArray[np.float64]
__version__: str

class Model:
    """A robot model (immutable) with its own workspace. ``M(q) a + C(q, v) v + G(q) = tau`` without joint
    friction, ``C`` Christoffel-consistent (``Mdot = C + C^T``)."""

    @staticmethod
    def from_urdf(
        path: str,
        gravity: Sequence[float] | None = None,
        tip: str | None = None,
        mimic: str = "coupled",
        strict_inertia: bool = False,
    ) -> Model:
        """A URDF file; ``mimic`` is ``"coupled"`` (mimic joints follow their source) or ``"independent"``.
        Raises ``UrdfError`` naming the element, ``ModelError`` for an unreadable file."""
    @staticmethod
    def from_dh(path: str, gravity: Sequence[float] | None = None, tip: str | None = None) -> Model:
        """A DH table (TOML). Raises ``DhError`` naming the link and key."""
    @staticmethod
    def planar2(**params: float) -> Model:
        """The thesis's planar 2-link arm in closed form; parameters ``l1 l2 lc1 lc2 m1 m2 i1 i2 g``."""
    @property
    def nq(self) -> int: ...
    @property
    def nv(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def joint_types(self) -> list[str]: ...
    @property
    def frames(self) -> list[str]: ...
    @property
    def tip(self) -> str: ...
    @property
    def limits(self) -> dict[str, F64]:
        """``lower``, ``upper``, ``velocity``, ``effort`` per coordinate (``inf`` where none is stated)."""
    @property
    def mass(self) -> float: ...
    @property
    def warnings(self) -> list[str]: ...
    def rnea(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> F64:
        """``tau = M(q) a + C(q, v) v + G(q)``: ``(nv,)`` or ``(N, nv)``."""
    def crba(self, q: ArrayLike) -> F64:
        """``M(q)``: ``(nv, nv)`` or ``(N, nv, nv)``."""
    def aba(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> F64:
        """``a = M(q)^-1 (tau - C(q, v) v - G(q))``: ``(nv,)`` or ``(N, nv)``."""
    def gravity(self, q: ArrayLike) -> F64:
        """``G(q)``: ``(nv,)`` or ``(N, nv)``."""
    def nle(self, q: ArrayLike, v: ArrayLike) -> F64:
        """``C(q, v) v + G(q)``: ``(nv,)`` or ``(N, nv)``."""
    def coriolis(self, q: ArrayLike, v: ArrayLike) -> F64:
        """``C(q, v)``: ``(nv, nv)`` or ``(N, nv, nv)``."""
    def mass_dot(self, q: ArrayLike, v: ArrayLike) -> F64:
        """``dM/dt = C + C^T``: ``(nv, nv)`` or ``(N, nv, nv)``."""
    def jacobian(self, q: ArrayLike, frame: str | None = None) -> F64:
        """World-aligned frame Jacobian at the frame origin: ``(6, nv)`` (linear rows first) or ``(N, 6, nv)``."""
    def fk(self, q: ArrayLike, frame: str | None = None) -> tuple[F64, F64]:
        """``(position (3,), rotation (3, 3))`` or ``((N, 3), (N, 3, 3))`` in world coordinates."""
    def ik(
        self,
        target: Sequence[float],
        q0: Sequence[float] | None = None,
        frame: str | None = None,
        elbow: str = "down",
        tolerance: float = 1e-12,
        max_iterations: int = 200,
    ) -> F64:
        """Joint positions ``(nv,)`` placing the frame origin at ``target`` (m). Raises ``IkError``,
        ``UnreachableError``."""

class Scenario:
    """A scenario (the schema of armctl's scenario files); immutable, ``with_`` returns an edited copy."""

    @staticmethod
    def load(path: str) -> Scenario: ...
    @staticmethod
    def thesis() -> Scenario: ...
    @staticmethod
    def from_toml(text: str, base_dir: str | PathLike[str] | None = None) -> Scenario: ...
    @staticmethod
    def from_dict(d: Mapping[str, Any], base_dir: str | PathLike[str] | None = None) -> Scenario: ...
    @property
    def name(self) -> str: ...
    def to_dict(self) -> dict[str, Any]: ...
    def to_toml(self) -> str: ...
    def with_(self, **changes: Any) -> Scenario:
        """Shorthands ``kp kd controller t_end integrator rtol atol dt record_dt control_rate q0 v0 effects
        reference robot name``; any other key is a dotted key path (``**{"robot.m2": 4.0}``)."""
    def validate(self) -> list[str]: ...
    def model(self) -> Model: ...
    def run(self) -> Run:
        """Simulates; raises ``ScenarioError`` or ``DivergedError`` (with ``t`` and ``state``)."""
    def certify(
        self,
        simulate: bool = False,
        optimize: bool = False,
        scale: float | None = None,
        alpha: float | None = None,
        theta: float | None = None,
        mu: float | None = None,
        c: float | None = None,
        velocity_limit: float | None = None,
        rigor_boxes: int | None = None,
    ) -> dict[str, Any]: ...

class Run:
    """A finished run: samples as numpy arrays (one row per recorded sample), metrics, and the CLI's files."""

    @property
    def t(self) -> F64: ...
    @property
    def q(self) -> F64: ...
    @property
    def qd(self) -> F64: ...
    @property
    def v(self) -> F64: ...
    @property
    def vd(self) -> F64: ...
    @property
    def dq(self) -> F64: ...
    @property
    def dqd(self) -> F64: ...
    @property
    def e(self) -> F64: ...
    @property
    def de(self) -> F64: ...
    @property
    def tau(self) -> F64: ...
    @property
    def tip(self) -> F64: ...
    @property
    def tip_ref(self) -> F64: ...
    @property
    def V(self) -> F64: ...
    @property
    def metrics(self) -> dict[str, Any]: ...
    @property
    def health(self) -> list[str]: ...
    @property
    def wall_time_s(self) -> float: ...
    def csv(self) -> str: ...
    def to_pandas(self) -> Any: ...
    def write(self, out: str | PathLike[str] | None = None, figures: bool = True) -> list[str]: ...
    def report_html(self) -> str: ...
    def _repr_html_(self) -> str: ...

def certify(
    scenario: Scenario,
    simulate: bool = False,
    optimize: bool = False,
    scale: float | None = None,
    alpha: float | None = None,
    theta: float | None = None,
    mu: float | None = None,
    c: float | None = None,
    velocity_limit: float | None = None,
    rigor_boxes: int | None = None,
) -> dict[str, Any]:
    """The corrected Lyapunov certificate: the dict ``armctl certify --json`` prints."""

def _sweep(
    path: str,
    out: str | None = None,
    threads: int | None = None,
    resume: bool = False,
    shard: str | None = None,
    figures: bool = True,
    progress: Any = None,
) -> tuple[str, dict[str, Any]]:
    """Runs a sweep file into its folder (``armctl.sweep`` wraps it); returns ``(results.csv, sweep.json)``."""

def check_model(
    scenario: Scenario,
    samples: int = 2000,
    seed: int = 1,
    rigor_boxes: int = 1000,
    control_rate: float | None = None,
    max_delay: int = 16,
) -> dict[str, Any]:
    """Model properties with worst residuals, robot constants, sampled-data analysis: ``check-model --json``."""

def tune(
    scenario: Scenario,
    alpha: float | None = None,
    target_r1: float | None = None,
    poles: Sequence[tuple[float, float] | complex] | None = None,
    bandwidth: float | None = None,
    at: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Certified gain scales and pole placement: the dict of ``armctl tune --json``."""
