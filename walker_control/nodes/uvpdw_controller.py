"""The ``uvpdw_controller`` node.

Underactuated VPDW, hip torque only: u_H = M g tan(phi) X_g' / theta_H', Eq. (23).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import ClassVar

from walker_control.nodes.controller_node import ControllerNode, run_controller


class UVPDWController(ControllerNode):
    """Underactuated VPDW, hip torque only: u_H = M g tan(phi) X_g' / theta_H', Eq. (23)."""

    law_name: ClassVar[str] = "uvpdw"
    gains: ClassVar[tuple[str, ...]] = ("phi",)


def main(argv: Sequence[str] | None = None) -> int:
    return run_controller(UVPDWController, argv)


if __name__ == "__main__":
    sys.exit(main())
