"""What a retargeting found, as plain data for ``skincli inspect --map`` and the notes of
the commands: the map, the joints left out on both sides, axes, sizes, units and scale."""

from __future__ import annotations

import numpy as np

from .names import ROLES


def report(retargeting) -> dict:
    joint_map, solver = retargeting.joint_map, retargeting.solver
    source, target = retargeting.source.skeleton, retargeting.target.skeleton
    pairs = [{"role": role, "source": source.names[joint_map.source_roles[role]],
              "target": target.names[joint_map.target_roles[role]]}
             for role in ROLES if role in joint_map.target_roles]
    roles = set(joint_map.target_roles.values())
    for chain in solver.chains.values():
        followed = " / ".join(source.names[s] for s in chain.source_points[:-1])
        pairs += [{"role": "chain", "source": followed, "target": target.names[t]}
                  for t in chain.target if t not in roles]
    pairs += [{"role": "", "source": source.names[s], "target": target.names[t]}
              for s, t in joint_map.extras]
    used = set(joint_map.source_roles.values()) | {s for s, _ in joint_map.extras}
    used |= {int(s) for chain in solver.chains.values() for s in chain.source_points}
    driven = set(int(t) for t in solver.driven)
    return {
        "map": pairs, "how": joint_map.how,
        "unmapped_source": [n for j, n in enumerate(source.names) if j not in used],
        "unmapped_target": [n for j, n in enumerate(target.names) if j not in driven],
        "scale": retargeting.scale,
        "source": _side(retargeting.sides[0]), "target": _side(retargeting.sides[1]),
        "axes": _axes_text(retargeting.axes), "notes": list(retargeting.notes),
    }


def _side(side) -> dict:
    meters, unit = side.unit
    found = {"unit": unit, "meters_per_unit": meters}
    if side.size is not None:
        found.update(standing_hip_height=side.size.hip_height, height=side.size.height,
                     height_m=side.size.height * meters, sole=side.size.sole)
    if side.axes is not None:
        found.update(up=axis_name(side.axes[:, 1]), forward=axis_name(side.axes[:, 2]),
                     left=axis_name(side.axes[:, 0]))
    return found


def axis_name(vector) -> str:
    """"+Y" for a coordinate axis, else the vector's components."""
    vector = np.asarray(vector, float)
    k = int(np.argmax(np.abs(vector)))
    if abs(abs(vector[k]) - 1.0) < 1e-9:
        return f"{'+' if vector[k] > 0 else '-'}{'XYZ'[k]}"
    return "(" + ", ".join(f"{v:.3f}" for v in vector) + ")"


def _axes_text(axes) -> str:
    """How the source's coordinate axes land in the target's, e.g. "x -> -X, y -> +Z, z -> +Y"."""
    return ", ".join(f"{name} -> {axis_name(axes[:, k])}" for k, name in enumerate("xyz"))


def report_lines(found: dict, source_name: str, target_name: str):
    """The report as text, a line at a time."""
    yield f"map {source_name} -> {target_name}  ({found['how']})"
    width = max([len(p["source"]) for p in found["map"]] + [6]) + 2
    for pair in found["map"]:
        role = f"[{pair['role']}]" if pair["role"] else ""
        yield f"  {pair['source']:<{width}}-> {pair['target']}  {role}".rstrip()
    for side, key in (("source", "unmapped_source"), ("target", "unmapped_target")):
        names = found[key]
        shown = ", ".join(names) if names else "none"
        yield f"unmapped {side} joints ({len(names)}): {shown}"
    for side in ("source", "target"):
        info = found[side]
        metres = "" if "guessed" in info["unit"] else f" ({info['height_m']:.2f} m)"
        size = (f"standing hip height {info['standing_hip_height']:.4g}, height {info['height']:.4g}"
                f"{metres}, " if "standing_hip_height" in info else "")
        axes = f", up {info['up']}, forward {info['forward']}" if "up" in info else ""
        yield f"{side}: {size}unit {info['unit']}{axes}"
    yield f"axes: source {found['axes']}"
    yield f"scale: {found['scale']:.6g} (target standing hip height / source's)"
    for note in found["notes"]:
        yield f"note: {note}"
