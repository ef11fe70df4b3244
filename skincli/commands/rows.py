"""A job list's row -> the request the same command line means, by that command's own
click parser: ``parse_row`` is what ``skincli batch`` hands to ``batch.run_batch``.

    parse_row("render", {"rig": "arm", "size": "64x48"}, set(), base, "out/a.mp4")
      -> RenderRequest(...)   # what `skincli render BASE/arm --size 64x48 -o out/a.mp4` asks

Columns are the command's long options without dashes. Flags take true/false (yes/no,
1/0); options that repeat take a JSON list or values separated by ';'. Paths are taken
from ``base`` (the job list's folder); a bundled rig's name stays a name. A default (a
column in ``defaulted``) that is no option of this command is left out (-D size=... and
an export job). Every problem is a SkincliError of one line naming the column or option.
"""

from __future__ import annotations

import difflib
import importlib
from pathlib import Path

import click

from ..errors import SkincliError

# Options batch sets itself.
RESERVED = {"jobs": "batch decides how the work is split",
            "help": "not an option of a job"}


def parse_row(command: str, columns: dict, defaulted, base: Path, output: str):
    """The request of one row (see the module)."""
    parser = command_of(command)
    try:
        arguments = command_arguments(parser, command, columns, Path(base), defaulted)
        arguments += ["-o", output] + (["--jobs", "1"] if command == "export" else [])
        return request_of(command, parser, arguments)
    except click.ClickException as error:
        raise SkincliError(error.format_message(), code="USAGE") from None


def command_of(name: str) -> click.Command:
    return importlib.import_module(f"skincli.commands.{name}").__dict__[f"{name}_command"]


def request_of(name: str, command: click.Command, arguments: list[str]):
    """The request ``skincli NAME ARGUMENTS`` means, by the command's own parser."""
    from ..requests import RequestError

    with command.make_context(name, list(arguments), obj={"quiet": True}) as ctx:
        request = importlib.import_module(f"skincli.commands.{name}").request_of(ctx.params)
    try:
        return request.validate()
    except RequestError as error:
        raise click.BadParameter(error.detail, param_hint=error.option) from None


def command_arguments(command: click.Command, name: str, columns: dict, base: Path,
                      defaulted=frozenset()) -> list[str]:
    """The arguments of ``skincli NAME`` that a row's columns stand for."""
    table = _options(command)
    rig_param = next(p for p in command.params if p.name == "rig")
    arguments = []
    for key, value in columns.items():
        if key == "rig":
            arguments.insert(0, _resolved(value, rig_param, base))
            continue
        if key in RESERVED:
            raise SkincliError(f"column {key!r} cannot be set per job: {RESERVED[key]}")
        if key not in table:
            if key in defaulted:
                continue
            close = difflib.get_close_matches(key, list(table), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise SkincliError(f"unknown column {key!r}: not an option of skincli {name}{hint}")
        param, negative = table[key]
        if getattr(param, "is_bool_flag", param.is_flag):
            chosen = param.opts if _truth(value, key) != negative else param.secondary_opts
            if chosen:
                arguments.append(_long(chosen))
            continue
        values = value if isinstance(value, list) else (str(value).split(";") if param.multiple else [value])
        for item in values:
            if not (item is None or (isinstance(item, str) and not item.strip())):
                arguments += [_long(param.opts), _resolved(item, param, base)]
    return arguments


def _options(command: click.Command) -> dict:
    """option name without dashes -> (parameter, whether it is the negative spelling)."""
    table = {}
    for param in command.params:
        if isinstance(param, click.Option):
            for opt in param.opts:
                if opt.startswith("--"):
                    table[opt[2:]] = (param, False)
            for opt in param.secondary_opts:
                table[opt[2:]] = (param, True)
    return table


def _resolved(value, param, base: Path) -> str:
    from ..load import BUNDLED

    text = str(value).strip()
    if not isinstance(param.type, click.Path):
        return text
    path = Path(text).expanduser()
    full = path if path.is_absolute() else base / path
    if param.name == "rig" and text in BUNDLED and not full.exists():
        return text  # a bundled rig's name
    return str(full)


def _long(opts) -> str:
    return next((o for o in opts if o.startswith("--")), opts[0])


def _truth(value, key: str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "y", "on"):
        return True
    if text in ("0", "false", "no", "n", "off"):
        return False
    raise SkincliError(f"column {key!r} is a flag: expected true or false, got {value!r}")
