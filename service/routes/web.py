"""The service's web page: GET / (submit jobs, the job list) and GET /jobs/{id} (one job), both the
same HTML shell, and its three assets under /web/ (one script module, one style sheet, one icon).

The page is plain HTML, CSS and one JavaScript module (service/web/), written for this service: no
framework, no build step, nothing fetched from another host (the service may run air-gapped). The
script reads everything it shows from the REST API of this same service: the simulation form is
generated from /openapi.json (each field's unit, range, default and description come from the one
parameter schema), jobs from /v1/jobs, progress from the events stream, results, figures and time
series from the job's routes; refusals show the service's own messages beside their fields. With API
keys configured the page asks for a key, keeps it in the browser's local storage and sends it as
X-API-Key: it shows that key's jobs only, as the API does.
"""

from __future__ import annotations

from importlib import resources

from fastapi import APIRouter
from fastapi.responses import HTMLResponse, Response

from ..problems import Problem, shown

router = APIRouter(include_in_schema=False)

_WEB = resources.files("flexswim.service").joinpath("web")
# name -> media type: the only files served under /web/ (a fixed list: no path from the request
# reaches the file system).
ASSETS = {
    "app.js": "text/javascript; charset=utf-8",
    "app.css": "text/css; charset=utf-8",
    "icon.svg": "image/svg+xml",
}
# The shell and the assets change only with the installed package: the browser revalidates them.
_NO_STALE = {"Cache-Control": "no-cache"}


def _shell() -> HTMLResponse:
    return HTMLResponse(_WEB.joinpath("index.html").read_text(encoding="utf-8"), headers=_NO_STALE)


@router.get("/")
def home() -> HTMLResponse:
    """The web page: a form to submit a simulation, a preset sweep or a spec file, and the job list."""
    return _shell()


@router.get("/jobs/{job_id}")
def job_page(job_id: str) -> HTMLResponse:
    """One job's page (the script reads the job through the API, with the caller's key)."""
    return _shell()


@router.head("/web/{name}")
@router.get("/web/{name}")
def asset(name: str) -> Response:
    """One of the page's assets."""
    if name not in ASSETS:
        raise Problem(404, f"no web asset {shown(name)}; the page has: {', '.join(ASSETS)}")
    return Response(_WEB.joinpath(name).read_bytes(), media_type=ASSETS[name], headers=_NO_STALE)
