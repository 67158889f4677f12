"""Errors a pipeline can act on: each carries the exit code the CLI returns.

Exit codes: 2 usage (arguments, input path, output path), 3 input rejected (the file opened but is
broken, holds nothing to rig, or is not a humanoid), 4 rigging failed on an input that looked riggable.
Every message is one line naming the file or prim it is about.
"""

from __future__ import annotations


class AutoRigError(Exception):
    """Base of every error usd-autorig raises on purpose."""

    exit_code = 4

    def __init__(self, message: str):
        # One line always: a batch log greps these.
        super().__init__(" ".join(str(message).split()))


class UsageError(AutoRigError):
    """Bad arguments, a missing input path or an output path that cannot be written."""

    exit_code = 2


class InputError(AutoRigError):
    """The input opened but cannot be rigged: broken, empty, or not a humanoid."""

    exit_code = 3


class NotHumanoidError(InputError):
    """The body map did not find what a humanoid has (two legs, two arms, a head)."""


class RigFailure(AutoRigError):
    """Our fault: the input looked riggable but a stage of the method failed on it."""

    exit_code = 4
