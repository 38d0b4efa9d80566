"""The exceptions armctl raises. Each derives from :class:`ArmctlError` and from the built-in exception it is a
kind of, so ``except ValueError`` and ``except armctl.ArmctlError`` both catch a bad scenario."""


class ArmctlError(Exception):
    """Base class of every armctl error."""


class ShapeError(ArmctlError, ValueError):
    """An argument has the wrong shape or length, or is not finite."""


class ModelError(ArmctlError, ValueError):
    """A robot model is invalid, or an algorithm cannot run on it (a massless chain in ``aba``)."""


class UrdfError(ModelError):
    """A URDF file is invalid or unsupported; the message names the element."""


class DhError(ModelError):
    """A DH table is invalid; the message names the link and key."""


class UnreachableError(ModelError):
    """A Cartesian target is out of the arm's reach."""


class IkError(ArmctlError, RuntimeError):
    """Inverse kinematics did not converge or met a singular pose."""


class ScenarioError(ArmctlError, ValueError):
    """A scenario (file, dict or edit) is invalid; the message names the key, as the command line does."""


class DivergedError(ArmctlError, RuntimeError):
    """A simulation left the finite numbers (or the divergence threshold).

    Attributes: ``t`` the time (s), ``state`` the last state ``[q, v]`` (a list of 2 nv numbers)."""

    def __init__(self, message, t, state):
        super().__init__(message)
        self.t = t
        self.state = state


class CertifyError(ArmctlError, ValueError):
    """A certificate cannot be computed for this scenario (outside the theorem's class, or bad knobs)."""


class OutputError(ArmctlError, OSError):
    """An output folder cannot be written (not writable, a symbolic link, or in use by another armctl)."""


class InternalError(ArmctlError, RuntimeError):
    """A bug in armctl (a Rust panic caught at the boundary). Please report it with the call that raised it."""
