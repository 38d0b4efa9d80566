"""armctl from Python: robot-arm dynamics, PD-plus-gravity control and Lyapunov certificates.

The numbers come from the same Rust code as the ``armctl`` command line (nothing is computed twice or
differently):

* :class:`Model` - a robot (``Model.from_urdf``, ``Model.from_dh``, ``Model.planar2``) and its algorithms on numpy
  arrays (``rnea``, ``crba``, ``aba``, ``gravity``, ``nle``, ``coriolis``, ``mass_dot``, ``jacobian``, ``fk``,
  ``ik``); pass ``(N, nv)`` arrays for a batch computed on every core with the GIL released.
* :class:`Scenario` - a scenario file, dict or the built-in thesis scenario; ``with_`` edits it, ``run`` simulates
  it into a :class:`Run` (numpy columns, ``metrics``, ``write`` for the command line's files and report).
* :func:`certify` - the corrected Lyapunov certificate, the dict ``armctl certify --json`` prints.
* :func:`check_model`, :func:`tune` - the model's properties and constants, certified gain scales and pole
  placement: the dicts of ``armctl check-model --json`` and ``armctl tune --json``.
* :func:`sweep` - a sweep file run into its folder as ``armctl sweep`` does, returned as a table (DataFrame).
* :mod:`armctl.errors` - the exceptions, each also a ``ValueError``/``RuntimeError``/``OSError`` as fits.
"""

from . import errors
from ._armctl import Model, Run, Scenario, __version__, certify, check_model, tune
from .sweeps import sweep, sweep_manifest
from .errors import (
    ArmctlError,
    CertifyError,
    DhError,
    DivergedError,
    IkError,
    InternalError,
    ModelError,
    OutputError,
    ScenarioError,
    ShapeError,
    UnreachableError,
    UrdfError,
)

__all__ = [
    "Model",
    "Scenario",
    "Run",
    "certify",
    "check_model",
    "tune",
    "sweep",
    "sweep_manifest",
    "errors",
    "ArmctlError",
    "CertifyError",
    "DhError",
    "DivergedError",
    "IkError",
    "InternalError",
    "ModelError",
    "OutputError",
    "ScenarioError",
    "ShapeError",
    "UnreachableError",
    "UrdfError",
    "__version__",
]
