"""``skincli inspect [file|skeleton|animation|mesh|weights] [RIG]``: what a rig holds.
The file section (what the file declares: format, unit, axes) is shown only for rigs
whose format declares something (FBX)."""

from __future__ import annotations

import json

import click

from .common import context_of, rig_options

SUBJECTS = ("file", "skeleton", "animation", "mesh", "weights")


@click.command("inspect")
@click.argument("subject", required=False, metavar="[file|skeleton|animation|mesh|weights]")
@rig_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
@click.option("--check", is_flag=True, help="List every finding about the input (with --json as JSON).")
@click.option("--map", "motion", metavar="SOURCE", type=click.Path(dir_okay=True),
              help="Show how SOURCE's joints map onto RIG's for --motion: the map, the joints "
              "left out on both sides, the axes, sizes, units and scale.")
@click.option("--map-file", type=click.Path(dir_okay=False),
              help="With --map: a map file to use instead of the automatic map.")
@click.pass_context
def inspect_command(ctx, subject, rig, mesh, skeleton, animation_files, weights, as_json, check,
                    motion, map_file):
    """Show a rig's skeleton tree, clips, mesh and weight statistics (all by default),
    and what the file declares (unit, axes) when it declares anything; with --map
    SOURCE, how SOURCE's motion would be retargeted onto RIG.

    RIG defaults to the bundled cat.
    """
    from .. import diagnose

    if subject is not None and subject not in SUBJECTS:
        if rig is not None:
            raise click.BadParameter(f"{subject!r}: choose from {', '.join(SUBJECTS)}",
                                     param_hint="SUBJECT")
        subject, rig = None, subject  # `skincli inspect path/to/rig`
    if check:
        return _check(ctx, rig, mesh, skeleton, animation_files, weights, as_json)
    from ..requests import RigSource
    from ..run import load_rig

    source = RigSource(rig, mesh, skeleton, tuple(animation_files), weights)
    loaded = load_rig(source, context_of(ctx))
    if motion is not None:
        return _map(ctx, loaded, motion, map_file, as_json)
    if map_file is not None:
        raise click.UsageError("--map-file goes with --map SOURCE")
    subjects = [subject] if subject else [s for s in SUBJECTS if s != "file" or loaded.metadata]
    reports = {name: diagnose.REPORTS[name](loaded) for name in subjects}
    if as_json:
        body = reports[subject] if subject else {"rig": loaded.name, "source": loaded.source, **reports}
        click.echo(json.dumps(body, indent=2))
        return
    click.echo(f"rig {loaded.name}  ({loaded.source})")
    for name in subjects:
        click.echo("")
        for line in TEXT[name](reports[name]):
            click.echo(line)


def _map(ctx, target, motion, map_file, as_json):
    """The retargeting report of SOURCE onto the loaded rig (``retarget.report``)."""
    from ..requests import RigSource
    from ..retarget import prepare
    from ..retarget.report import report_lines
    from ..run import load_rig

    source = load_rig(RigSource(motion), context_of(ctx))
    found = prepare(source, target, map_file or "auto").report()
    if as_json:
        click.echo(json.dumps({"source": source.source, "target": target.source, **found}, indent=2))
        return
    for line in report_lines(found, source.name, target.name):
        click.echo(line)


def _check(ctx, rig, mesh, skeleton, animation_files, weights, as_json):
    """Every finding about the input on stdout, errors included (then exit status 1,
    with the error's one line on stderr too). Under --strict warnings count as errors."""
    from .. import load
    from ..errors import SkincliError

    try:
        loaded = load(rig, mesh=mesh, skeleton=skeleton, animations=list(animation_files),
                      weights=weights)
    except SkincliError as error:
        _print_findings(error.finding.file, getattr(error, "warnings", []) + [error.finding],
                        as_json)
        raise
    _print_findings(loaded.source, loaded.findings, as_json)
    if (ctx.find_root().obj or {}).get("strict"):
        context_of(ctx).report(loaded.findings)  # raises on the first warning


def _print_findings(source, findings, as_json):
    if as_json:
        click.echo(json.dumps({"source": source, "findings": [f.as_dict() for f in findings]},
                              indent=2))
        return
    for f in findings:
        click.echo(f"{f.severity}: {f.line()} [{f.code}]")
    if all(f.severity == "note" for f in findings):  # notes say how a valid input reads
        click.echo(f"{source}: no problems found")


_FILE_LABELS = {"format": "format", "creator": "creator", "application": "application",
                "unit": "unit", "unit_scale_factor": "UnitScaleFactor", "up": "up axis",
                "front": "front axis", "right": "right axis", "fps": "frame rate (fps)",
                "curve_samples_per_key_interval": "curve samples per key interval"}


def _file_text(report):
    if not report:
        yield "file: declares no units or axes"
        return
    yield "file:"
    for key, label in _FILE_LABELS.items():
        if key in report:
            yield f"  {label}: {report[key]:g}" if isinstance(report[key], float) else \
                f"  {label}: {report[key]}"
    if "unit_meters" in report:
        yield f"  coordinates: as in the file ({report['unit_meters']:g} m per unit, not converted)"
    if report.get("empty_animation_stacks"):
        yield ("  animation stacks without keys (not clips): "
               + ", ".join(report["empty_animation_stacks"]))


def _skeleton_text(report):
    yield f"skeleton: {report['joint_count']} joints, {report['roots']} root(s), depth {report['depth']}"
    names = [joint["name"] for joint in report["joints"]]
    width = max([len("  " * j["depth"] + j["name"]) for j in report["joints"]] + [4]) + 2
    parent_width = max([len(n) for n in names] + [6]) + 2
    yield f"  index  {'name':<{width}}{'parent':<{parent_width}}bind position (x, y, z)"
    for joint in report["joints"]:
        label = "  " * joint["depth"] + joint["name"]
        parent = names[joint["parent"]] if joint["parent"] >= 0 else "-"
        x, y, z = joint["position"]
        yield (f"  {joint['index']:>5}  {label:<{width}}{parent:<{parent_width}}"
               f"{x:>9.4f} {y:>9.4f} {z:>9.4f}")


def _animation_text(report):
    if not report["clip_count"]:
        yield "animations: none (renders show the default pose: the joints' own transforms)"
        return
    yield f"animations: {report['clip_count']}"
    for clip in report["clips"]:
        moving = clip["animated_joints"]
        shown = ", ".join(moving[:6]) + (f", ... ({len(moving)} in all)" if len(moving) > 6 else "")
        keys = f"{clip['frames']} key{'s' * (clip['frames'] != 1)}"
        yield (f"  [{clip['index']}] {clip['name']}: {keys} at {clip['fps']:.4g} fps "
               f"(rendered at {clip['output_fps']:.4g} fps), "
               f"{clip['duration']:.3f} s from t = {clip['start']:g}, {'/'.join(clip['interpolation'])}")
        yield f"      moving joints: {shown or 'none'}"
        if clip["animated_morph_targets"]:
            yield f"      morph targets animated: {', '.join(clip['animated_morph_targets'])}"


def _mesh_text(report):
    if not report["present"]:
        yield "mesh: none (skeleton only)"
        return
    box = report["bounding_box"]
    yield (f"mesh: {report['vertices']} vertices, {report['triangles']} triangles, "
           f"{report['materials']} material(s)")
    yield f"  bounding box: min {box['min']}  max {box['max']}  size {box['size']}"
    yield (f"  watertight: {'yes' if report['watertight'] else 'no'}, components: {report['components']}, "
           f"winding consistent: {'yes' if report['winding_consistent'] else 'no'}")
    targets = report["morph_targets"]
    if targets:
        yield f"  morph targets: {len(targets)}"
        for m, target in enumerate(targets):
            yield (f"    [{m}] {target['name']}: default weight {target['default_weight']:g}, "
                   f"moves {target['vertices_moved']} vertices")


def _weights_text(report):
    if not report["present"]:
        yield "weights: none"
        return
    histogram = ", ".join(f"{k}: {n}" for k, n in report["influences_histogram"].items())
    yield (f"weights: {report['vertices']} vertices, {report['slots']} slots per vertex, "
           f"{report['bones']} bones")
    yield f"  influences per vertex (count: vertices): {histogram}"
    yield f"  worst deviation of a sum from 1: {report['worst_sum_deviation']:.2e}"
    for finding in report["renormalized_on_load"]:
        yield f"  renormalized on load: {finding['message']}"
    unused = report["joints_without_weight"]
    yield f"  joints with no weight: {', '.join(unused) if unused else 'none'}"
    yield "  vertices per joint: " + ", ".join(f"{k} {v}" for k, v in report["vertices_per_joint"].items())


TEXT = {"file": _file_text, "skeleton": _skeleton_text, "animation": _animation_text, "mesh": _mesh_text,
        "weights": _weights_text}
