"""The case study and its report: figures, tables and the self-contained HTML page.

Names are imported on first use (`mpmkit._lazy`): `diagnose_record` loads no Matplotlib.
"""

from mpmkit._lazy import attach as _attach

__getattr__, __dir__, __all__ = _attach(
    __name__,
    {
        "mpmkit.detection": ("plot_pcc", "plot_pmr"),
        "._case_study": ("CaseStudy", "reproduce", "table4"),
        "mpmkit.diagnosis": ("Diagnosis", "diagnose_record"),
        "._nonlinear": ("NonlinearRun", "NonlinearStudy", "nonlinear_study"),
        "._trajectories": ("plot_trajectories",),
        "._diagnosis_page": ("diagnosis_html",),
        "._control": ("plot_cost",),
        "._html": ("PAGE_CSS",),
    },
)
