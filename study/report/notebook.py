# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# <!-- The source of report/index.html.  `python -m study.reproduce` renders it
# through study.report.render.render_report; open this file in Jupyter (jupytext) to
# read or re-run the report interactively.  Every number shown is read from
# results.json (ours) or aurv_drake.model.paper (the paper's printed values); nothing is
# typed in here. -->

# %% tags=["parameters"]
# Defaults for an interactive session; render_report injects its own values
# in the cell after this one.
import os

# Jupyter starts the kernel in study/; the repository root is then its parent.
REPO_ROOT = os.environ.get("AURV_REPO_ROOT") or (".." if os.path.basename(os.getcwd()) == "study" else ".")
RESULTS_PATH = os.environ.get("AURV_RESULTS", os.path.join(REPO_ROOT, "report", "results.json"))
TIMESERIES_PATH = os.environ.get("AURV_TIMESERIES", "")   # default: timeseries.npz beside results.json
OUT_DIR = os.environ.get("AURV_REPORT_DIR", "")           # default: the directory of results.json
STRICT = os.environ.get("AURV_STRICT", "1") != "0"        # 0: show what is missing instead of failing
PANELS_PATH = ""      # figure panels drawn ahead (study.report.figures.draw_panels); "" draws them here
RENDER_START = None
REPLAY = None         # True: the render writes replay_fig9.html beside the page; None: link it if it is there

# %%
import sys
import time

if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

from IPython.display import HTML, display

from study.report import render

report = render.ReportData.load(RESULTS_PATH, TIMESERIES_PATH or None, OUT_DIR or None, strict=STRICT,
                                panels=PANELS_PATH or None, replay=REPLAY)
display(HTML(render.header_html(report)))
display(HTML(render.findings_html(report)))

# %% [markdown]
# The study runs every scenario under named *conditions*: the paper's stated ones (ideal fins)
# and a realistic fin servo.  Every controller is tuned with the same optimizer, budget,
# objective and training manoeuvres, separately for each condition.

# %%
display(HTML(render.conditions_html(report)))
display(HTML(render.tuning_html(report)))

# %% [markdown]
# ## Fig. 3: the controller configuration
#
# The paper's Figure 3 is the cascade of the 3D mission: Serret-Frenet guidance and
# backstepping laws (kinematics) feeding the robust state-feedback laws (dynamics) of the
# diving and steering planes.  Ours is drawn from the Drake `Diagram` the study simulates.

# %%
display(HTML(render.fig3_html(report)))

# %% [markdown]
# <h2 id="linearization">Linearization and polytope (Section 5, Tables 2-3)</h2>
#
# The nominal Jacobians of eq. (19) at the paper's operating points and the four vertices of
# each plane's polytope, computed with Drake's automatic differentiation, next to the
# matrices printed in Section 5.

# %%
display(HTML(render.tables23_html(report)))
display(HTML(render.linearization_html(report)))

# %% [markdown]
# <h2 id="synthesis">Robust gains: P, Q, R and K of both planes</h2>

# %%
display(HTML(render.synthesis_html(report)))

# %% [markdown]
# <h2 id="audit">Audit of the paper's gains</h2>
#
# Does the printed design satisfy the paper's own conditions?  The checks below are
# recomputed from the printed P, R and K on the polytope vertices computed from our model
# (Tables 2 and 3 print them; ours match the printed entries to the printed precision).

# %%
display(HTML(render.audit_html(report)))

# %% [markdown]
# ## Simulations (Figs. 5-9)
#
# Each figure shows the paper's panels under the paper's condition (ideal fins) with every
# controller: our robust gain, the same gain with the corrected laws, the paper's printed gain
# and ANFSMC [40] (the paper compares with it in Figs. 6, 8, 9).  Under each panel a short
# discussion gives what it shows, the key numbers of the run and the paper's statement with
# our verdict.  The realistic condition's panels and metrics are in the collapsible block under
# each figure.  The metrics feed the claims ledger.  First, the gains each controller actually
# ran with.

# %%
display(HTML(render.controllers_html(report)))

# %%
display(HTML(render.scenario_figure_html(report, "fig5")))

# %%
display(HTML(render.scenario_figure_html(report, "fig6")))

# %%
display(HTML(render.scenario_figure_html(report, "fig7")))

# %%
display(HTML(render.scenario_figure_html(report, "fig8")))
from study.report.fig8 import fig8_diagnosis_html  # noqa: E402 (the diagnosis of the proposed gain's runs)

display(HTML(fig8_diagnosis_html(report)))
display(HTML(render.table4_html(report)))

# %%
display(HTML(render.scenario_figure_html(report, "fig9")))
display(HTML(render.paper_gain_window_html(report)))

# %% [markdown]
# <h2 id="claims">Claims ledger</h2>

# %%
display(HTML(render.claims_html(report)))
display(HTML(render.sensitivity_html(report)))

# %% [markdown]
# <h2 id="robustness">Robustness beyond the paper</h2>
#
# The method, Figs. R1-R6 with their discussions, the tables behind them (collapsed), the two
# results that looked like bugs explained, and what the study means for the paper's ±10 % claim.

# %%
display(HTML(render.robustness_html(report)))

# %% [markdown]
# <h2 id="assumptions">Assumptions and corrections</h2>

# %%
display(HTML(render.assumptions_html(report)))

# %% [markdown]
# <h2 id="environment">Environment</h2>

# %%
display(HTML(render.environment_html(
    report, render_seconds=None if RENDER_START is None else time.time() - RENDER_START)))
