"""The command line: ``skincli inspect|render|weights|export|compare|retarget|sheet|plot|batch|
annotations``.

Each command lives in ``skincli/commands/<name>.py`` and imports its heavy
dependencies (pyrender, trimesh, numba) inside the command, so ``skincli --help``
starts fast. Input problems print one line ``skincli: error: FILE[:PLACE]: what is
wrong`` and exit 1; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import signal
import sys

import click

from .progress import INTERRUPTED

# name -> module in skincli.commands that defines a click command of that name.
COMMANDS = {
    "inspect": "inspect",
    "render": "render",
    "weights": "weights",
    "export": "export",
    "compare": "compare",
    "retarget": "retarget",
    "sheet": "sheet",
    "plot": "plot",
    "batch": "batch",
    "annotations": "annotations",
}


class LazyGroup(click.Group):
    """Imports a command's module only when that command runs (or --help lists it)."""

    def list_commands(self, ctx):
        return [name for name in COMMANDS if self._module(name) is not None]

    def get_command(self, ctx, name):
        module = self._module(name)
        return getattr(module, name + "_command", None) if module else None

    @staticmethod
    def _module(name):
        if name not in COMMANDS:
            return None
        try:
            return importlib.import_module(f"skincli.commands.{COMMANDS[name]}")
        except ModuleNotFoundError as error:
            if error.name == f"skincli.commands.{COMMANDS[name]}":
                return None  # command not built yet
            raise


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show tracebacks instead of one-line errors.")
@click.option("-q", "--quiet", is_flag=True, help="No progress or notes on stderr.")
@click.option("--strict", is_flag=True, help="Treat warnings about the input as errors.")
@click.version_option(package_name="skincli")
@click.pass_context
def cli(ctx, debug, quiet, strict):
    """Render, inspect and export skeletal animation.

    With no RIG argument the commands use the bundled cat (assets/cat). A RIG is a
    native rig folder, a glTF 2.0 file (.glb/.gltf), a BVH file or an FBX file (.fbx,
    with the extra skincli[fbx]).
    """
    from .progress import set_quiet

    ctx.ensure_object(dict)
    ctx.obj.update(debug=debug, quiet=quiet, strict=strict)
    set_quiet(quiet)


def main(argv=None) -> int:
    from .errors import SkincliError

    args = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in args
    if argv is None:  # the real command: `kill` cleans up as Ctrl-C does (temporaries go)
        signal.signal(signal.SIGTERM, _interrupted)
        signal.signal(signal.SIGINT, _interrupted)
        if INTERRUPTED.is_set():  # Ctrl-C while Python was still starting (__main__)
            click.echo("skincli: interrupted", err=True)
            return 130
    try:
        # make_context + invoke rather than cli.main, which prints an empty line to
        # stderr before turning Ctrl-C into Abort.
        with cli.make_context("skincli", args) as ctx:
            cli.invoke(ctx)
    except click.exceptions.Abort:
        click.echo("skincli: interrupted", err=True)
        return 130
    except click.ClickException as error:
        error.show()
        return error.exit_code
    except click.exceptions.Exit as done:
        return done.exit_code
    except SkincliError as error:
        if debug:
            raise
        click.echo(f"skincli: error: {error}", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("skincli: interrupted", err=True)
        return 130
    except Exception as error:  # still one line: an I/O failure, or a bug in skincli
        if INTERRUPTED.is_set():  # the interrupt, wrapped by Python (in __set_name__ in an import)
            click.echo("skincli: interrupted", err=True)
            return 130
        if debug:
            raise
        click.echo(_unexpected(error), err=True)
        return 1
    return 0


def _interrupted(signum, frame):
    INTERRUPTED.set()
    raise KeyboardInterrupt


def _unexpected(error: Exception) -> str:
    if isinstance(error, OSError) and error.strerror:  # disk full, permission, ...
        where = f"{error.filename}: " if error.filename else ""
        return f"skincli: error: {where}{error.strerror}"
    if isinstance(error, MemoryError):
        return "skincli: error: out of memory (try fewer frames or a smaller size)"
    detail = str(error).splitlines()[0] if str(error) else ""
    return (f"skincli: internal error: {type(error).__name__}{': ' + detail if detail else ''} "
            "(run with --debug for the traceback)")


if __name__ == "__main__":
    sys.exit(main())
