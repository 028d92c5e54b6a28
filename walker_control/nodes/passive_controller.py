"""The ``passive_controller`` node: Zero torque: passive dynamic walking (on a downhill slope)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import ClassVar

from walker_control.nodes.controller_node import ControllerNode, run_controller


class PassiveController(ControllerNode):
    """Zero torque: passive dynamic walking (on a downhill slope)."""

    law_name: ClassVar[str] = "passive"
    gains: ClassVar[tuple[str, ...]] = ()


def main(argv: Sequence[str] | None = None) -> int:
    return run_controller(PassiveController, argv)


if __name__ == "__main__":
    sys.exit(main())
