"""The ``otpviz`` command line. Errors are one line on stderr and a non-zero exit."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from otpviz import __version__

app = typer.Typer(
    help="otpviz: visual debugging of object-transfer-point (OTP) prediction for human-initiated handovers.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


class UserError(Exception):
    """A problem with the user's input: reported as one line, exit code 2."""


def fail(message: str, code: int = 2) -> None:
    typer.echo(f"otpviz: error: {message}", err=True)
    raise typer.Exit(code)


def check_output(path: Path, force: bool) -> Path:
    """Refuse to overwrite without ``--force``; the folder must exist and be writable."""
    if path.exists() and not force:
        raise UserError(f"{path}: exists; pass --force to overwrite it")
    if path.is_dir():
        raise UserError(f"{path}: is a folder, expected a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{path}: folder {parent} is not writable")
    return path


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _run(fn):
    """Turn the errors users cause into one line and exit 2 (Ctrl-C: exit 130)."""
    from otpviz.evaluation.datasets import DataError

    try:
        return fn()
    except (UserError, DataError) as exc:
        fail(str(exc))
    except KeyError as exc:  # unknown config names
        fail(str(exc.args[0]) if exc.args else str(exc))
    except KeyboardInterrupt:
        typer.echo("otpviz: interrupted", err=True)
        raise typer.Exit(130) from None


ConfigOpt = Annotated[
    Optional[list[str]],
    typer.Option("--config", "-c", help="Predictor configuration (repeatable), or 'all'. Default: paper."),
]


@app.command("eval")
def eval_cmd(
    paths: Annotated[Optional[list[Path]], typer.Argument(help="Motion CSVs or folders of them (dataset format).")] = None,
    config: ConfigOpt = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the figures as JSON here.")] = None,
    csv_out: Annotated[Optional[Path], typer.Option("--csv", help="Write one row per motion and config here.")] = None,
    list_configs: Annotated[bool, typer.Option("--list-configs", help="List the configurations and exit.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing --json/--csv files.")] = False,
) -> None:
    """Score predictor configurations on recorded motions with the paper's protocol."""

    def body():
        from otpviz.evaluation.datasets import find_motion_files, load_motion
        from otpviz.evaluation.report import format_csv, format_table
        from otpviz.evaluation.runner import evaluate
        from otpviz.prediction.configs import CONFIGS, resolve_configs
        from otpviz.prediction.otp import ALIASES

        if list_configs:
            aliases = {v: k for k, v in ALIASES.items()}
            for name, cfg in CONFIGS.items():
                alias = f" (= {aliases[name]})" if name in aliases else ""
                typer.echo(f"{name + alias:20s} {cfg.description}")
            return
        if not paths:
            raise UserError("no motions given: pass motion CSVs or folders (see otpviz eval --help)")
        configs = resolve_configs(config)
        for out in (json_out, csv_out):
            if out is not None:
                check_output(out, force)
        files = find_motion_files(paths)
        motions = [load_motion(f) for f in files]
        with typer.progressbar(motions, label=f"{len(motions)} motions x {len(configs)} configs", file=sys.stderr) as bar:
            result = evaluate(bar, configs)
        if result.n_motions == 0:
            raise UserError(f"all {result.n_skipped} motions are marked invalid: nothing to score")
        typer.echo(format_table(result))
        if json_out is not None:
            write_text_atomic(json_out, json.dumps(result.to_json(), indent=1) + "\n")
            typer.echo(f"wrote {json_out}", err=True)
        if csv_out is not None:
            write_text_atomic(csv_out, format_csv(result))
            typer.echo(f"wrote {csv_out}", err=True)

    _run(body)


@app.command("synth-motions")
def synth_motions_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the motions into.")],
    count: Annotated[int, typer.Option("--count", "-n", help="Number of motions.")] = 6,
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same motions).")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing motions.")] = False,
) -> None:
    """Write parametric static handovers (the paper's setting) as hand trajectories with ground truth."""

    def body():
        from otpviz.evaluation.datasets import save_motion
        from otpviz.evaluation.synthetic import static_handover_set

        if not 1 <= count <= 10000:
            raise UserError(f"--count must be in 1..10000, got {count}")
        motions = static_handover_set(count, seed=seed)
        existing = [m.name for m in motions if (out / f"{m.name}.csv").exists()]
        if existing and not force:
            raise UserError(f"{out / (existing[0] + '.csv')}: exists; pass --force to overwrite")
        if out.exists() and not out.is_dir():
            raise UserError(f"{out}: is a file, expected a folder")
        for m in motions:
            save_motion(m, out)
        typer.echo(f"wrote {len(motions)} motions to {out}")

    _run(body)


@app.command("bench")
def bench_cmd(
    dataset: Annotated[Path, typer.Option(help="Motions to benchmark on (falls back to synthetic ones).")] = Path(
        "../shared/datasets/dynamic-handover/dev"
    ),
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the figures as JSON here.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --json file.")] = False,
) -> None:
    """Print speed figures (predictor update time, eval throughput)."""

    def body():
        from otpviz import bench

        if json_out is not None:
            check_output(json_out, force)
        figures = bench.run(dataset, echo=typer.echo)
        if json_out is not None:
            write_text_atomic(json_out, json.dumps(figures, indent=1) + "\n")
            typer.echo(f"wrote {json_out}", err=True)

    _run(body)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"otpviz {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """otpviz: visual debugging of object-transfer-point (OTP) prediction."""


if __name__ == "__main__":
    app()
