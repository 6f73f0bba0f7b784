"""The site-wide audit (``mpmkit audit site.toml``): every controller of a site diagnosed
on a local pool or a Dask cluster, resumable, and one dashboard ranking controllers and
sub-models by what their mismatch costs, linked to each diagnosis report."""

from mpmkit.audit._audit import (
    AuditResult,
    audit_controller,
    main_progress,
    ranked,
    run_audit,
    slice_last,
)
from mpmkit.audit._dashboard import audit_summary, dashboard_html, submodels
from mpmkit.audit._site import Controller, Site, load_site

__all__ = [
    "AuditResult",
    "Controller",
    "Site",
    "audit_controller",
    "audit_summary",
    "dashboard_html",
    "load_site",
    "main_progress",
    "ranked",
    "run_audit",
    "slice_last",
    "submodels",
]
