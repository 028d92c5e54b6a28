"""The ``ctr_controller`` node.

VPDW by the constant torque ratio u1 = mu u2, the CTR formula, Eq. (12) (flat feet).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import ClassVar

from walker_control.nodes.controller_node import ControllerNode, run_controller


class CTRController(ControllerNode):
    """VPDW by the constant torque ratio u1 = mu u2, the CTR formula, Eq. (12) (flat feet)."""

    law_name: ClassVar[str] = "ctr"
    gains: ClassVar[tuple[str, ...]] = ("phi", "mu")


def main(argv: Sequence[str] | None = None) -> int:
    return run_controller(CTRController, argv)


if __name__ == "__main__":
    sys.exit(main())
