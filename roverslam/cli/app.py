"""The Typer application and the conventions every command shares.

- Library errors (``RoverslamError``: ``ConfigError``, ``DatasetError``) print one clean
  message on stderr and exit 2, never a traceback. Anything else that escapes a command is
  an internal error: ``error: <type>: <message>`` and exit 1 (``-v`` prints the traceback);
  Ctrl-C exits 130 with one line.
- Help texts are plain text (no Rich markup, no RST), so units in brackets (``[deg]``) show;
  at any width the help column stays readable (roverslam/cli/help_text.py).
- ``--json`` prints the command's figures as one JSON object on stdout; logs go to stderr.
- Heavy imports (Open3D, GTSAM, KISS-ICP, matplotlib) happen inside the commands.
"""

from __future__ import annotations

import logging
import shutil
import sys
import traceback
from pathlib import Path
from typing import Any

import click
import typer

from roverslam.cli.help_text import HelpGroup, install
from roverslam.datasets.errors import RoverslamError
from roverslam.jsonio import to_json

log = logging.getLogger("roverslam")


VERBOSE_KEY = "roverslam.verbose"
try:  # Typer >= 0.20 carries its own copy of click
    from typer._click.exceptions import ClickException as _TyperClickException
except ImportError:  # pragma: no cover - older Typer runs on click itself
    _TyperClickException = click.exceptions.ClickException
# what click raises to end a command on purpose: usage errors, --help, typer.Exit, Ctrl-C's Abort
_CLICK_FLOW = (
    typer.Exit,
    typer.Abort,
    _TyperClickException,
    click.exceptions.ClickException,
    click.exceptions.Exit,
    click.exceptions.Abort,
)


class _ErrorMappingGroup(HelpGroup):
    """Maps library errors to exit code 2 with the message only, and any other exception to
    exit 1 with its type and message (the traceback with ``-v``); also under CliRunner. Every
    command under it formats its help as roverslam/cli/help_text.py says."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        install(self)

    def make_context(self, info_name: Any, args: Any, parent: Any = None, **extra: Any) -> Any:
        # help as wide as the terminal (COLUMNS, else the tty's), as Rich's was
        extra.setdefault("terminal_width", shutil.get_terminal_size().columns)
        extra.setdefault("max_content_width", 1000)
        return super().make_context(info_name, args, parent=parent, **extra)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except RoverslamError as err:
            click.echo(f"error: {err}", err=True)
            ctx.exit(2)
        except _CLICK_FLOW:
            raise  # click's own: usage errors (exit 2), typer.Exit, --help
        except KeyboardInterrupt:
            click.echo("error: interrupted", err=True)
            ctx.exit(130)
        except Exception as err:  # noqa: BLE001 - the last resort: no traceback for users
            if ctx.meta.get(VERBOSE_KEY):
                traceback.print_exc(file=sys.stderr)
            message = str(err)
            message = message if len(message) <= 500 else message[:500] + " ..."
            click.echo(
                f"error: {type(err).__name__}: {message} (an internal error; -v shows where)",
                err=True,
            )
            ctx.exit(1)


app = typer.Typer(
    cls=_ErrorMappingGroup,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="roverslam: simulate planetary rovers, render LIDAR, run and benchmark SLAM.",
)


@app.callback()
def _setup(
    ctx: typer.Context,
    verbose: bool = typer.Option(
        False, "--verbose", "-v", help="Debug logs on stderr, and an internal error's traceback."
    ),
):
    ctx.meta[VERBOSE_KEY] = verbose
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


def emit_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout (numpy types converted)."""
    typer.echo(to_json(obj))


def ensure_out(out: Path) -> Path:
    """Create the output folder, reporting a failure as a clean error."""
    from roverslam.datasets.errors import DatasetError

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create output folder: {err.strerror}") from None
    return out


SCENARIO_ARG = typer.Argument(
    None, help="Scenario YAML (default: the seed paper's scenario).", show_default=False
)
OUT_OPT = typer.Option(..., "--out", "-o", help="Folder to write results into.")
JSON_OPT = typer.Option(False, "--json", help="Print the figures as one JSON object on stdout.")

# the run's inputs, shared by ``bench`` and ``sweep`` (roverslam/bench/settings.py: resolve_setting)
OBSERVATIONS_OPT = typer.Option(
    "extracted", "--observations", help="extracted (from the scans) | ideal (the paper's sensor)"
)
ASSOCIATION_OPT = typer.Option("jcbb", "--association", help="jcbb | nn | oracle")
SLIP_MODEL_OPT = typer.Option(
    True,
    "--slip-model/--no-slip-model",
    help="Odometry noise with the scenario's expected slip (estimation.slip_mean, slip_sigma), "
    "or the paper's model without it.",
)
PAPER_OPT = typer.Option(
    False,
    "--paper",
    help="The paper's idealised setting: --observations ideal --association oracle "
    "--no-slip-model (labelled so in every table).",
)
PLUGIN_OPT = typer.Option(
    [],
    "--plugin",
    help="A plug-in estimator, module:attr (a roverslam.variants.VariantSpec or a list of "
    "them); repeatable. Installed packages' 'roverslam.variants' entry points load by "
    "themselves.",
)
# the executor of ``sweep`` and ``suite run`` (roverslam/executor.py: make_executor)
WORKERS_OPT = typer.Option(1, "--workers", "-j", min=1, help="Process-pool size.")
SCHEDULER_OPT = typer.Option(
    None, "--scheduler", help="Dask scheduler address, e.g. tcp://HOST:8786."
)
LOCAL_CLUSTER_OPT = typer.Option(
    None, "--local-cluster", min=1, help="Start a Dask LocalCluster of N workers."
)
KEEP_DATA_OPT = typer.Option(False, "--keep-data", help="Keep each run's dataset.")
