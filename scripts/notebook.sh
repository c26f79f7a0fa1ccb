#!/usr/bin/env bash
# Executes notebooks/ablations.ipynb headlessly (a real Jupyter kernel, matplotlib Agg) on a sweep
# folder and checks that it drew its figures; fails if any cell errors.
#   scripts/notebook.sh [SWEEP_DIR] [FIGURES_DIR]
# Defaults: the committed fixture tests/fixtures/sweep, and a fresh temporary folder.
# Installs into .venv only what the notebook needs (pinned), if it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
sweep=$(realpath "${1:-tests/fixtures/sweep}")
figures=${2:-$(mktemp -d -t gamap-figures.XXXXXX)}
mkdir -p "$figures"
figures=$(realpath "$figures")
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
if ! .venv/bin/python -c 'import matplotlib, nbclient, nbformat, ipykernel, scipy' 2>/dev/null; then
  .venv/bin/pip install --quiet --disable-pip-version-check \
    matplotlib==3.11.2 nbclient==0.11.0 nbformat==5.11.1 ipykernel==7.4.0 scipy==1.17.1
fi
start=$(date +%s)
GAMAP_SWEEP="$sweep" GAMAP_FIGURES="$figures" MPLBACKEND=Agg .venv/bin/python - <<'PY'
import os
import sys
import tempfile

import nbformat
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

nb = nbformat.read("notebooks/ablations.ipynb", as_version=4)
with tempfile.TemporaryDirectory() as sockets:
    # Talk to the kernel over local sockets rather than TCP ports.
    km = KernelManager(kernel_name="python3", transport="ipc", ip=os.path.join(sockets, "kernel"))
    # The kernel starts in notebooks/, as when the notebook is opened in Jupyter.
    client = NotebookClient(nb, km=km, timeout=120, resources={"metadata": {"path": "notebooks"}})
    try:
        client.execute()
    except CellExecutionError as e:
        sys.exit(f"notebooks/ablations.ipynb failed:\n{e}")
    finally:
        # The client leaves a kernel it was handed running; stop it before the sockets go.
        if km.has_kernel:
            km.shutdown_kernel(now=True)
PY
# The figures and tables this sweep's groups call for (a sweep part way through has fewer).
expected=$(.venv/bin/python - "$sweep/sweep.json" <<'PY'
import json, sys
index = json.load(open(sys.argv[1]))
groups = set(index["groups"])
want = {"na+ng": "sr_na_ng.png", "levels": "levels.png", "guidance": "error_types.png",
        "level-aggregation": "variants.png", "scorer": "variants.png", "fusion": "variants.png"}
names = {want[g] for g in groups if g in want} | {"paired.md", "verdicts.md"}
if any(p["config_hash"] != index["base_config_hash"] for p in index["points"]):
    names.add("paired.png")
print(" ".join(sorted(names)))
PY
)
for f in $expected; do
  if [ ! -s "$figures/$f" ]; then
    echo "notebooks/ablations.ipynb did not draw $f from $sweep" >&2
    exit 1
  fi
done
echo "notebook: $expected of $sweep in $figures ($(( $(date +%s) - start )) s)"
