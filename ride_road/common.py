"""What every road builder shares: the parsed common keys and the resolved-spec assembly."""

from __future__ import annotations

from dataclasses import dataclass

from ride_road.speed import SpeedProfile


@dataclass
class Common:
    """Keys read before the type-specific ones: the type, travel and an optional description."""

    kind: str
    speed: SpeedProfile
    source: str
    user_description: str | None = None
    seed_override: int | None = None

    def spec(self, params: dict) -> dict:
        """The resolved description: type, the type's parameters, speed, description."""
        out = {"type": self.kind, **params, **self.speed.to_spec()}
        if self.user_description is not None:
            out["description"] = self.user_description
        return out

    def describe(self, auto: str) -> str:
        """The user's ``description`` when given, else ``auto`` (the generated one)."""
        return self.user_description if self.user_description is not None else auto
