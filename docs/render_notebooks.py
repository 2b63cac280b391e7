"""Execute the study notebooks and store the executed copies the docs site renders.

``notebooks/*.ipynb`` are kept without outputs (the tests run them with tiny budgets). This script
runs each one top to bottom with its own (notebook) settings and writes the executed copy to
``docs/notebooks/<name>.ipynb``, with a first cell giving the command, date, wall time and machine
(``cloth_env.bench.report``). mkdocs-jupyter shows those copies as they are (no execution at build
time).

    python docs/render_notebooks.py                  # all notebooks
    python docs/render_notebooks.py integrators      # one
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # `agents` (not installed) for the training notebook


def main(argv=None) -> None:
    import nbclient
    import nbformat

    from cloth_env.bench.report import Run

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", help="notebook names without .ipynb (default: all)")
    p.add_argument("--timeout", type=int, default=1800, help="seconds per cell")
    a = p.parse_args(argv)
    names = a.names or sorted(f.stem for f in (ROOT / "notebooks").glob("*.ipynb"))
    out_dir = ROOT / "docs" / "notebooks"
    out_dir.mkdir(exist_ok=True)
    env = {"MPLBACKEND": "module://matplotlib_inline.backend_inline",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    for name in names:
        run = Run("docs/render_notebooks.py", [name])
        nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
        old = {k: os.environ.get(k) for k in env}
        os.environ.update(env)  # the kernel inherits the environment
        try:
            with tempfile.TemporaryDirectory(prefix="cloth_nb_") as tmp:
                os.environ["CLOTH_NB_LOG_DIR"] = tmp
                nbclient.NotebookClient(nb, timeout=a.timeout, kernel_name="python3",
                                        resources={"metadata": {"path": str(ROOT)}}).execute()
        finally:
            os.environ.pop("CLOTH_NB_LOG_DIR", None)
            for k, v in old.items():
                os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
        small = os.environ.get("CLOTH_NB_SMALL") == "1"
        note = (f"*Executed copy of `notebooks/{name}.ipynb`, run "
                + ("with `CLOTH_NB_SMALL=1` (the tests' small settings)" if small else "with its own settings")
                + ". Do not edit: re-run the command.*\n\n" + run.header())
        nb.cells.insert(0, nbformat.v4.new_markdown_cell(note))
        nbformat.write(nb, out_dir / f"{name}.ipynb")
        print(f"wrote {out_dir / f'{name}.ipynb'}", flush=True)


if __name__ == "__main__":
    main()
