"""The device protocols, named once. The CLI's --protocol choices, the live panel's and the
preferences' menus, the decoders, the simulator and the rig all take their names from here."""
from dataclasses import dataclass

from ..errors import InputError


@dataclass(frozen=True)
class Protocol:
    name: str  # the key everywhere: CLI flags, decoders, simulator, rig
    label: str
    description: str
    hub: bool  # True: one port carries all six sensors; False: one port per sensor
    baud: int
    device: str  # what the user plugs in, for messages

    @property
    def enum_key(self):
        return self.name.upper()


GAIP, WITMOTION, HIPNUC = "gaip", "witmotion", "hipnuc"
PROTOCOLS = {p.name: p for p in (
    Protocol(GAIP, "GAIP hub (one port)",
             "One hub carrying all six sensors on one port, GAIP's text line protocol", True, 921600,
             "GAIP hub"),
    Protocol(WITMOTION, "WitMotion (six ports)",
             "Six WitMotion WT901-family sensors, one port each, 11-byte frames", False, 115200,
             "WitMotion"),
    Protocol(HIPNUC, "HiPNUC HI221 hub (one port)",
             "One HiPNUC HI221 receiver carrying the wireless nodes, binary frames with CRC", True, 115200,
             "HiPNUC HI221 hub"),
)}
NAMES = tuple(PROTOCOLS)


def get(name, field="protocol"):
    """The Protocol called name (case-insensitive: Blender enum keys are upper case)."""
    proto = PROTOCOLS.get(str(name).lower())
    if proto is None:
        raise InputError(f"unknown protocol {name!r}; known: {', '.join(NAMES)}", field=field)
    return proto


def enum_items():
    """(key, label, description) items for a Blender EnumProperty."""
    return tuple((p.enum_key, p.label, p.description) for p in PROTOCOLS.values())
