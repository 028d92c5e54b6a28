"""The ``vpdw_controller`` node.

VPDW by uniform virtual gravity g tan(phi) along X, Eq. (8) (flat feet: ankle + hip).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import ClassVar

from walker_control.nodes.controller_node import ControllerNode, run_controller


class VPDWController(ControllerNode):
    """VPDW by uniform virtual gravity g tan(phi) along X, Eq. (8) (flat feet: ankle + hip)."""

    law_name: ClassVar[str] = "vpdw"
    gains: ClassVar[tuple[str, ...]] = ("phi",)


def main(argv: Sequence[str] | None = None) -> int:
    return run_controller(VPDWController, argv)


if __name__ == "__main__":
    sys.exit(main())
