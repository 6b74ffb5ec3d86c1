"""What objectworld_sim and map_sim share: a world built from parameters, latched, rebuilt on
a parameter change, with a change that would make an unusable world refused with the reason."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ["WorldSimulator"]


class WorldSimulator(Node):
    """Subclasses name their world_parameters, declare them, then call start_publishing()."""

    #: The parameters a world is built from; frame_id only relabels it.
    world_parameters: tuple[str, ...] = ()

    def start_publishing(self) -> None:
        """Build and publish the world of the current parameters (a bad override raises, so
        the node does not start), then watch for changes."""
        self._pending = self._build(self._values())
        self._publish_pending()
        # Registered after declaring: rclpy also calls post-set callbacks on declaration.
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

    def _values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in self.world_parameters}

    def _build(self, values: dict[str, Any]) -> Any:
        """The world for these parameter values; ValueError says why they are unusable."""
        raise NotImplementedError

    def _publish_pending(self) -> None:
        """Publish the world _build made last (latched)."""
        raise NotImplementedError

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        """Build the would-be world now, so a bad combination is refused with the reason."""
        changed = {p.name: p.value for p in parameters if p.name in self.world_parameters}
        if not changed:
            return SetParametersResult(successful=True)
        values = self._values()
        values.update(changed)
        try:
            self._pending = self._build(values)
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        if any(p.name in self.world_parameters or p.name == "frame_id" for p in parameters):
            # _validate (the only on-set callback) built the world from exactly these values.
            self._publish_pending()
