"""The agent contract's payload layouts as ctypes structures.

Built from ``layouts.json``, which a Rust test keeps equal to the ``#[repr(C)]``
structs of ``bess_bus`` (agent/CONTRACT.md), so these cannot drift: every structure
is checked field by field (offset, size) and as a whole (size, alignment) at import.
"""

import ctypes
import json
import os

_SCALARS = {
    "u8": ctypes.c_uint8,
    "u32": ctypes.c_uint32,
    "u64": ctypes.c_uint64,
    "f64": ctypes.c_double,
}

LAYOUTS = json.load(open(os.path.join(os.path.dirname(__file__), "layouts.json")))

_built = {}


def _ctype(ty):
    """`u32`, `[u8; 6]`, `Header`, `[AppliedRef; 16]` as a ctypes type."""
    ty = ty.replace(" ", "")
    if ty.startswith("["):
        inner, n = ty[1:-1].rsplit(";", 1)
        return _ctype(inner) * int(n)
    if ty in _SCALARS:
        return _SCALARS[ty]
    return _built[ty]


def _build(layout):
    type_name = layout["type_name"]
    fields = [(f["name"], _ctype(f["ty"])) for f in layout["fields"]]
    cls = type(
        layout["rust"],
        (ctypes.Structure,),
        {
            "_fields_": fields,
            # iceoryx2 matches a service's payload by this name, size and alignment.
            "type_name": staticmethod(lambda: type_name),
            "__doc__": f"{layout['rust']} (iceoryx2 type name {type_name}).",
        },
    )
    if ctypes.sizeof(cls) != layout["size"] or ctypes.alignment(cls) != layout["align"]:
        raise TypeError(
            f"{layout['rust']}: ctypes gives {ctypes.sizeof(cls)} bytes / alignment "
            f"{ctypes.alignment(cls)}, the contract says {layout['size']} / {layout['align']}"
        )
    for f in layout["fields"]:
        got = getattr(cls, f["name"])
        if (got.offset, got.size) != (f["offset"], f["size"]):
            raise TypeError(
                f"{layout['rust']}.{f['name']}: offset/size {got.offset}/{got.size}, "
                f"the contract says {f['offset']}/{f['size']}"
            )
    _built[layout["rust"]] = cls
    return cls


for _layout in LAYOUTS:
    _build(_layout)

Header = _built["Header"]
MeasurementMsg = _built["MeasurementMsg"]
SetpointMsg = _built["SetpointMsg"]
EdgeMsg = _built["EdgeMsg"]
AgentEventMsg = _built["AgentEventMsg"]
AppliedRef = _built["AppliedRef"]
TelemetryMsg = _built["TelemetryMsg"]
