"""String-valued enums for names that users and files give: spaces, guide presets, guide and segment kinds.

Each member equals its string (``Space.POLYNOMIAL == "polynomial"``), so checkpoints, JSON and
``PRESETS["1g"]`` keep working, while :meth:`Choice.parse` turns a string into a member at load time
with an error that lists the choices.
"""

from __future__ import annotations

from enum import Enum
from typing import TypeVar

C = TypeVar("C", bound="Choice")


class Choice(str, Enum):
    """A closed set of names; ``str(member)`` and f-strings give the bare name."""

    def __str__(self) -> str:
        return self.value

    @classmethod
    def parse(cls: type[C], value: object, what: str) -> C:
        """``value`` as a member; ValueError naming ``what`` and the choices if it is none of them."""
        try:
            return cls(value)
        except ValueError:
            choices = ", ".join(m.value for m in cls)
            raise ValueError(f"{what} must be one of {choices}, got {value!r}") from None
