"""`winded fit-face SESSIONS... -o MODEL.json`: train the learned expression engine from capture
sessions (docs/capture_sessions.md), as the paper did: one RBF SVR per component on mechanical
work, power, NHR and EPOC, targets normalized by each participant's expressiveness, C and gamma
by grid search with cross-validation grouped by participant.  Prints the held-out RMSE (% of
full scale) and correlation per component; writes the JSON model atomically (never a pickle).
Use it with `--engine MODEL.json` on animate, preview or live.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer


def _grid(text: str | None, default, name: str):
    from winded.errors import ParameterError

    if text is None:
        return tuple(default)
    try:
        vals = [float(p) for p in text.replace(" ", ",").split(",") if p]
    except ValueError:
        raise ParameterError(f"--{name} must be comma-separated numbers like '1e2,1e3,1e4', got {text!r}") from None
    if not vals or min(vals) <= 0:
        raise ParameterError(f"--{name} must list positive numbers, got {text!r}")
    return tuple(vals)


def register(app: typer.Typer) -> None:
    @app.command("fit-face")
    def fit_face_cmd(
        sessions: Annotated[List[Path], typer.Argument(help="Capture-session folders (participant.toml, motion.bvh, heart.*, face.csv).")],
        output: Annotated[Path, typer.Option("-o", "--output", help="Face-model JSON file to write.")] = Path("face-model.json"),
        c_grid: Annotated[Optional[str], typer.Option("--c-grid", help="C values to search, comma-separated. Default 1e-1..1e5 (paper's best: 1e3-1e6).")] = None,
        gamma_grid: Annotated[Optional[str], typer.Option("--gamma-grid", help="gamma values, comma-separated. Default 1e-5..1e1 (paper's best: 1e-5-1e-2, on unscaled features).")] = None,
        epsilon: Annotated[float, typer.Option("--epsilon", help="SVR epsilon, normalized weight units.")] = 0.02,
        folds: Annotated[int, typer.Option("--folds", help="Cross-validation folds, grouped by participant.")] = 5,
        sample_hz: Annotated[float, typer.Option("--sample-hz", help="Training rows per second of session.")] = 4.0,
        max_samples: Annotated[int, typer.Option("--max-samples", help="At most this many rows (random, seeded); SVR time grows ~N^2.")] = 3000,
        seed: Annotated[int, typer.Option("--seed", help="Seed of the row subsampling.")] = 0,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No table.")] = False,
    ):
        """Train one SVR per expression component from capture sessions and save the model as JSON."""
        from rich.console import Console
        from rich.table import Table

        from winded.cli.common import progress_sink
        from winded.errors import ParameterError
        from winded.expression.learned import DEFAULT_C_GRID, DEFAULT_GAMMA_GRID, fit_face
        from winded.capture import build_dataset, load_session

        if not 2 <= folds <= 50:
            raise ParameterError(f"--folds must be between 2 and 50, got {folds}")
        if not 0 <= epsilon < 1:
            raise ParameterError(f"--epsilon must be in [0, 1), got {epsilon}")
        if not 0.1 <= sample_hz <= 120:
            raise ParameterError(f"--sample-hz must be between 0.1 and 120, got {sample_hz}")
        if max_samples < 10:
            raise ParameterError(f"--max-samples must be at least 10, got {max_samples}")
        cg = _grid(c_grid, DEFAULT_C_GRID, "c-grid")
        gg = _grid(gamma_grid, DEFAULT_GAMMA_GRID, "gamma-grid")
        loaded = [load_session(p) for p in sessions]  # validate every folder before the long work
        err = Console(stderr=True)
        with progress_sink(not quiet) as progress:
            progress("reading sessions", 0.0)
            data = build_dataset(loaded, sample_hz=sample_hz)
            model = fit_face(data, C_grid=cg, gamma_grid=gg, epsilon=epsilon, n_splits=folds,
                             max_samples=max_samples, seed=seed, progress=progress)
        model.save(output)
        if not quiet:
            rep = model.report
            table = Table(title=f"held-out participants ({rep['n_participants']} participants, "
                                f"{rep['n_samples']} rows, {rep['cv_folds']} folds)")
            for col in ("component", "C", "gamma", "support vectors", "RMSE % of range", "r"):
                table.add_column(col, justify="right" if col != "component" else "left")
            for name, c in rep["components"].items():
                table.add_row(name, f"{c['C']:g}", f"{c['gamma']:g}", str(c["n_support"]),
                              f"{c['heldout_rmse_pct']:.1f}", f"{c['heldout_r']:.2f}")
            err.print(table)
            capped = sum(c["fits_capped_at_max_iter"] for c in rep["components"].values())
            if capped:
                err.print(f"[yellow]{capped} fits stopped at the iteration cap (large C); their scores are approximate[/yellow]")
        err.print(f"wrote {output}")
