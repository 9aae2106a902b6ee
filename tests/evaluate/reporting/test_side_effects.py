"""No side effects on the caller's process: importing the evaluator and drawing its figures
leave matplotlib's backend and pyplot's figure registry alone."""

from __future__ import annotations

import subprocess
import sys


def test_drawing_figures_keeps_the_callers_matplotlib_backend() -> None:
    code = (
        "import sys\n"
        "import matplotlib\n"
        "matplotlib.use('svg')\n"
        "import armbench.evaluate\n"
        "from pathlib import Path\n"
        "import tempfile\n"
        "import numpy as np\n"
        "from armbench.evaluate.reporting.figures import response_figure\n"
        "from armbench.analysis.plots import save_standard_figures\n"
        "t = np.linspace(0, 1, 50)[:, None]\n"
        "tr = {'t': t[:, 0], 'y': t, 'u': t, 'r': t, 'u_max': np.array([1.0])}\n"
        "d = Path(tempfile.mkdtemp())\n"
        "response_figure(d / 'r.png', 'marques-steps-stable/1V', {'a': tr, 'b': tr})\n"
        "assert (d / 'r.png').stat().st_size > 1000\n"
        "import matplotlib.pyplot as plt\n"  # python-control imports it anyway
        "print(matplotlib.get_backend(), len(plt.get_fignums()))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["svg", "0"]  # the backend kept, no figure left in pyplot


def test_reproducing_a_document_keeps_the_callers_matplotlib_backend() -> None:
    """``armbench reproduce``'s figures are drawn without pyplot too."""
    code = (
        "import matplotlib, tempfile\n"
        "matplotlib.use('svg')\n"
        "from armbench.evaluate.papers.reproduce import write\n"
        "write(tempfile.mkdtemp(), ['khan'])\n"
        "import matplotlib.pyplot as plt\n"
        "print(matplotlib.get_backend(), len(plt.get_fignums()))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["svg", "0"]


def test_a_scenario_registered_after_a_call_is_seen() -> None:
    """No cache over the public, mutable ``SCENARIOS``: a label read before its scenario was
    registered is not stuck on the unknown answer."""
    import dataclasses

    from armbench.evaluate.reporting.report import category, task_of
    from armbench.evaluate.spec.scenarios import SCENARIOS

    label = "my-noise-copy/10x"
    assert (task_of(label), category(label)) == ("?", "tracking")
    SCENARIOS["my-noise-copy"] = dataclasses.replace(SCENARIOS["khan-noise"], name="my-noise-copy")
    try:
        assert (task_of(label), category(label)) == ("khan-tracking", "robustness")
    finally:
        del SCENARIOS["my-noise-copy"]
    assert task_of(label) == "?"
