"""The run folder that the notebooks share: ``runs/<cruise_id>/``.

Each notebook stage (:mod:`adcpkit.chain.workbench`) writes its results here and the next stage
reads them back, so any stage can be rerun alone. Layout::

    runs/<cruise_id>/
        data/       netCDF: the cruise as loaded, the heading-corrected and rotated cruises,
                    stage results (heading.nc, bottomtrack.nc, watertrack.nc, ...)
        tables/     table3.csv/.md/.tex, table4.csv/.md/.tex
        figures/    *.png (and *.pdf when asked for)
        codas/      CODAS-compatible text files (ens_hcorr.asc, .cal, adcpcal.out, btcaluv.out)
        notebooks/  executed notebooks (batch runs)
        summary.json

Every stage records its call in the folder's ``manifest.json`` (:func:`recorded_stage`,
:mod:`adcpkit.chain.manifest`).

A folder that a run of another process holds (``adcpkit run`` or ``batch`` on it: its ``LOCK``
file) is refused with one line naming that run; the run's own notebooks write freely. JSON
files (``summary.json``) are written whole or not at all (a temporary file renamed), and a
write that fails (a full disk) raises an ``OSError`` that names the file.
"""

from __future__ import annotations

import functools
import inspect
import json
import os
from dataclasses import dataclass
from pathlib import Path

import xarray as xr

from adcpkit.io import open_cruise, save_cruise
from adcpkit.io.inputs import cruise_id_of, resolve_input
from adcpkit.report.tables import latex_table, markdown_table

__all__ = ["RunFolder", "StageOutput", "figure_formats", "default_runs_dir", "run_folder", "run_folder_for",
           "as_run_folder", "recorded_stage"]


#: Resolution of the PNG figures of a run folder, dots per inch.
FIGURE_DPI = 200
#: Datasets read by :meth:`RunFolder.open_dataset` in this process, by (path, size, mtime, inode,
#: checked), the least recently used first; at most ``_READ_CACHE_SIZE``.
_READ_CACHE: dict = {}
_READ_CACHE_SIZE = 4


def _inline_backend() -> bool:
    """True when matplotlib's backend is IPython's inline one (figures drawn as PNG at the end
    of each cell), without importing matplotlib if nothing has."""
    import sys

    mpl = sys.modules.get("matplotlib")
    return mpl is not None and "inline" in mpl.get_backend()


def figure_formats() -> tuple[str, ...]:
    """Figure files :meth:`RunFolder.save_figure` writes: ``$ADCPKIT_FIGURE_FORMATS`` (set by the
    runner from the configuration's ``figure_formats``, e.g. ``png,pdf``), default PNG only."""
    env = os.environ.get("ADCPKIT_FIGURE_FORMATS", "")
    fmts = tuple(f.strip().lower() for f in env.split(",") if f.strip())
    return fmts or ("png",)


class RunFolder:
    """Files of one cruise's run (see the module docstring).

    Parameters
    ----------
    run_dir : str or path-like
        The folder, created with its subfolders if missing.
    """

    def __init__(self, run_dir: str | Path):
        from adcpkit.chain.manifest import check_run_folder_free

        self.path = Path(run_dir)
        check_run_folder_free(self.path)
        with _naming(self.path):
            for sub in ("data", "tables", "figures", "codas"):
                (self.path / sub).mkdir(parents=True, exist_ok=True)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def dataset_path(self, name: str) -> Path:
        return self.path / "data" / f"{name}.nc"

    def save_dataset(self, name: str, ds: xr.Dataset) -> Path:
        """Write ``data/<name>.nc`` (replacing an earlier run's file)."""
        path = self.dataset_path(name)
        with _naming(path):
            return save_cruise(ds, path, overwrite=True)

    def open_dataset(self, name: str, *, cruise: bool = False) -> xr.Dataset:
        """Read ``data/<name>.nc``; `cruise=True` checks it against the data model.

        A file read before in this process and unchanged since (the same size, modification
        time and inode: a rewrite renames a new file into place) is not read again: a copy of
        what was read is returned (``_READ_CACHE``; the chain's stages read the cruise
        files of stage 1 three times each in one kernel).
        """
        path = self.dataset_path(name)
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: run the stage that writes {name!r} first")
        st = path.stat()
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, cruise)
        if key in _READ_CACHE:
            _READ_CACHE[key] = _READ_CACHE.pop(key)  # the most recently used last
            return _READ_CACHE[key].copy(deep=True)
        if cruise:
            ds = open_cruise(path)
        else:
            with xr.open_dataset(path) as f:
                ds = f.load()
        _READ_CACHE[key] = ds.copy(deep=True)
        while len(_READ_CACHE) > _READ_CACHE_SIZE:
            _READ_CACHE.pop(next(iter(_READ_CACHE)))
        return ds

    def save_table(self, name: str, df, *, markdown: str | None = None,
                   latex: str | None = None) -> list[Path]:
        """Write ``tables/<name>.csv`` (full precision, no pandas index column: a named index
        becomes the first column), ``.md`` and ``.tex`` (`markdown`, `latex`: ready renderings;
        the default LaTeX is a booktabs tabular, see :func:`adcpkit.report.tables.latex_table`)."""
        base = self.path / "tables" / name
        with _naming(base.with_suffix(".csv")):
            (df.reset_index() if df.index.name is not None else df).to_csv(base.with_suffix(".csv"), index=False)
        with _naming(base.with_suffix(".md")):
            base.with_suffix(".md").write_text(markdown if markdown is not None
                                               else markdown_table(df, default_format="{:.4f}"))
        if latex is None:
            flat = df.reset_index() if df.index.name is not None else df
            latex = latex_table(flat.map(lambda v: f"{v:.4f}" if isinstance(v, float) else v))
        with _naming(base.with_suffix(".tex")):
            base.with_suffix(".tex").write_text(latex)
        return [base.with_suffix(s) for s in (".csv", ".md", ".tex")]

    def save_figure(self, name: str, fig, *, formats: tuple[str, ...] | None = None,
                    show: bool | None = None) -> list[Path]:
        """Write ``figures/<name>.png`` (200 dpi) and the other `formats` (default:
        :func:`figure_formats`, PNG only unless the run asks for PDF).

        Under the inline backend (a notebook, headless or not), the figure is drawn once: the
        PNG written is shown as the cell's image (:meth:`show_figure`, at the size the inline
        backend would show it) and the figure is closed, instead of being drawn again at the
        end of the cell for the notebook (twice: pyplot's redraw, then the inline PNG).

        Parameters
        ----------
        name : str
            File name without suffix.
        fig : matplotlib.figure.Figure
            The figure.
        formats : tuple of str, keyword-only
            File formats (``"png"``, ``"pdf"``, ...).
        show : bool, keyword-only
            Show the PNG written and close the figure (default: under the inline backend, when
            a PNG is written); False: only write the files (the figure stays open, as it is).
        """
        from adcpkit.report.figures.files import write_png

        base = self.path / "figures" / name
        # the tight bounding box once for every format (bbox_inches="tight" draws the figure
        # an extra time per file), with savefig's default padding of 0.1 inch
        bbox = fig.get_tightbbox(fig.canvas.get_renderer()).padded(0.1)
        out = []
        for fmt in formats or figure_formats():
            path = base.with_suffix(f".{fmt}")
            with _naming(path):
                if fmt == "png":  # RGB: pdflatex copies it into the report as it is
                    write_png(fig, path, dpi=FIGURE_DPI, bbox_inches=bbox)
                else:
                    fig.savefig(path, bbox_inches=bbox)
            out.append(path)
        png = base.with_suffix(".png")
        if show is None:
            show = png in out and _inline_backend()
        if show and png in out:
            import matplotlib.pyplot as plt
            from IPython.display import display

            display(self.show_figure(name, dpi=fig.dpi))
            plt.close(fig)
        return out

    def show_figure(self, name: str, *, dpi: float | None = None):
        """``figures/<name>.png`` as a notebook image (:class:`IPython.display.Image`), shown at
        `dpi` displayed pixels per figure inch.

        Parameters
        ----------
        name : str
            File name without suffix (as given to :meth:`save_figure`).
        dpi : float, keyword-only
            Displayed pixels per inch (default: ``figure.dpi`` of matplotlib's rc, the size the
            inline backend shows a figure at); the file's 200 dpi keep it sharp on HiDPI
            screens, as the inline backend's "retina" format does.
        """
        import matplotlib
        from IPython.display import Image

        path = self.path / "figures" / f"{name}.png"
        with _naming(path):
            data = path.read_bytes()
        width, height = (int.from_bytes(data[k:k + 4], "big") for k in (16, 20))  # the IHDR chunk
        scale = (dpi or matplotlib.rcParams["figure.dpi"]) / FIGURE_DPI
        return Image(data=data, format="png", width=round(width * scale), height=round(height * scale))

    @property
    def run_id(self) -> str | None:
        """The run id of ``manifest.json`` (written by :func:`adcpkit.chain.runner.run_chain`), or None
        for a folder written interactively."""
        from adcpkit.chain.manifest import run_id_of

        return run_id_of(self.path)

    def save_text(self, name: str, text: str) -> Path:
        """Write ``codas/<name>`` (a CODAS-compatible text file)."""
        p = self.path / "codas" / name
        with _naming(p):
            p.write_text(text)
        return p

    def save_json(self, name: str, obj: dict) -> Path:
        """Write ``<name>.json`` at the top of the run folder, whole or not at all (a temporary
        file renamed: ``summary.json`` is never half-written)."""
        from adcpkit.chain.manifest import write_text_atomically

        p = self.path / f"{name}.json"
        return write_text_atomically(p, json.dumps(obj, indent=2, sort_keys=True, default=float))

    def load_json(self, name: str) -> dict:
        p = self.path / f"{name}.json"
        if not p.exists():
            raise FileNotFoundError(f"{p} is missing: run the stage that writes it first")
        return json.loads(p.read_text())



class _naming:
    """Re-raise an OSError without a file name (a full disk: "No space left on device"), or the
    netCDF library's RuntimeError ("NetCDF: HDF error"), with the name of the file being
    written."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if kind is not None and issubclass(kind, OSError) and not err.filename:
            raise OSError(err.errno, err.strerror or str(err), str(self.path)) from err
        if kind is RuntimeError:
            raise RuntimeError(f"{err} (writing {self.path})") from err
        return False


def as_run_folder(run_dir: str | Path | RunFolder) -> RunFolder:
    """`run_dir` as a :class:`RunFolder` (a RunFolder is returned as it is)."""
    return run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)


def default_runs_dir() -> Path:
    """``$ADCPKIT_RUNS_DIR``, else ``runs/`` of the checkout (when adcpkit runs from one), else
    ``./runs``."""
    env = os.environ.get("ADCPKIT_RUNS_DIR")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").exists():
        return root / "runs"
    return Path.cwd() / "runs"


def run_folder(run_dir: str | Path | None, cruise_id: str) -> RunFolder:
    """The run folder: `run_dir` if given (non-empty), else ``default_runs_dir()/<cruise_id>``."""
    return RunFolder(Path(run_dir) if run_dir else default_runs_dir() / cruise_id)


def run_folder_for(cruise: str | Path, run_dir: str | Path | None = None) -> RunFolder:
    """The run folder of a cruise (path or ``sample:<name>``): `run_dir`, or
    ``default_runs_dir()/<cruise_id>`` (:func:`adcpkit.io.inputs.cruise_id_of`)."""
    return RunFolder(Path(run_dir)) if run_dir else run_folder(None, cruise_id_of(cruise))


@dataclass
class StageOutput:
    """What a stage computed (for plotting in the notebook) and where it wrote it.

    ``run`` is None for a stage that writes outside a run folder (the raw pings of notebook 00,
    the calibration history); its files are then reported by their paths.
    """

    run: RunFolder | None
    results: dict
    notes: list
    written: list

    def __getitem__(self, key):
        return self.results[key]

    def report(self) -> str:
        """Notes and the files written, as text."""
        lines = [f"note: {n}" for n in self.notes]
        lines += [f"wrote {p.relative_to(self.run.path) if self.run is not None else p}" for p in self.written]
        return "\n".join(lines)


def _jsonable(v):
    if isinstance(v, RunFolder):
        return str(v.path)
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return repr(v)


def recorded_stage(stage: str):
    """Decorator: record each call of a stage in the run folder's ``manifest.json``
    (:func:`adcpkit.chain.manifest.record_stage`: a folder written interactively gets one too),
    with the stage's parameters and its cruise file (an argument ``cruise``) with its sha256."""
    def wrap(func):
        sig = inspect.signature(func)

        @functools.wraps(func)
        def inner(*args, **kwargs):
            out = func(*args, **kwargs)
            from adcpkit.chain.manifest import file_record, record_stage

            bound = sig.bind(*args, **kwargs)
            params = {k: v for k, v in bound.arguments.items() if k not in ("run_dir", "cruise")}
            for k, p in sig.parameters.items():  # **params flattened
                if p.kind is inspect.Parameter.VAR_KEYWORD and k in params:
                    params.update(params.pop(k))
            inputs = []
            if "cruise" in bound.arguments:
                path = resolve_input(bound.arguments["cruise"]).path
                if path.is_file():
                    inputs.append(file_record(path, role="cruise"))
            record_stage(out.run.path, stage, parameters=_jsonable(params), inputs=inputs,
                         cruise_id=out.run.path.name)
            return out
        return inner
    return wrap
