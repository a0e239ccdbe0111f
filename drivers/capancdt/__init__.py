"""Micro-Epsilon capaNCDT displacement sensors: the 6200 on Ethernet, the 61x4 on RS-485.

Protocols are pure modules (`ascii`, `stream`, `telegram`); the drivers (`ethernet`, `rs485`)
add the transports. pyserial is imported only when a 61x4 is opened. See docs/capancdt.md.
"""

from drivers.capancdt.ethernet import CapaNCDT6200
from drivers.capancdt.rs485 import CapaNCDT61x4

__all__ = ["CapaNCDT61x4", "CapaNCDT6200"]
