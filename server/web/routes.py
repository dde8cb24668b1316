"""HTML pages: challenge list, leaderboards with plots, submission pages, the token and upload
forms. Thin: every number comes from the services (leaderboard rows, submission views) and the
evaluator's stored results; every rule (auth, quotas, validation) is the services' own.

Every response carries a Content-Security-Policy without inline scripts or styles (the JS and CSS
are the two static files below), ``X-Content-Type-Options: nosniff`` and ``frame-ancestors 'none'``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import orjson
from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from markupsafe import Markup

from evaluator.joints import JOINT_NAMES
from evaluator.report import COLUMNS, column_values

from .. import headers
from ..models import TERMINAL_STATUSES
from ..services import catalog, submissions, tasks3d
from ..services.errors import InvalidUpload, NotFound, ServiceError, Unauthorized
from ..services.leaderboard import available_tasks
from ..services.readmodel import team_submissions
from ..services.summaries import summarize
from ..tasks import TASKS
from . import favicon, plots
from .auth import COOKIE, check_token, page_principal
from .board import BOARDS, board_query

HERE = Path(__file__).resolve().parent
STATIC = {"style.css": "text/css; charset=utf-8", "app.js": "text/javascript; charset=utf-8"}
SECURITY_HEADERS = headers.PAGES

templates = Jinja2Templates(directory=str(HERE / "templates"))
templates.env.globals.update(task_title=lambda t: TASKS[t].title if t in TASKS else t, board_query=board_query)
# The footer of pages that show no task's numbers (the challenge list, forms, errors).
GENERAL_FOOTER = "posetrack-bench evaluation server; leaderboards and plots are rendered from the evaluator's stored results."
templates.env.filters["num"] = lambda v, digits=1: "–" if v is None or v != v else f"{v:.{digits}f}"
router = APIRouter(include_in_schema=False)


def _runtime(request: Request):
    return request.app.state.runtime


def _page(request: Request, name: str, context: dict, status: int = 200, started: float | None = None) -> HTMLResponse:
    rt = _runtime(request)
    context.setdefault("principal", page_principal(rt, request))
    context.setdefault("footer", GENERAL_FOOTER)
    response = templates.TemplateResponse(request, name, context, status_code=status)
    response.headers.update(SECURITY_HEADERS)
    response.headers["Cache-Control"] = "no-store"
    if started is not None:
        response.headers["Server-Timing"] = f"render;dur={(time.perf_counter() - started) * 1000:.1f}"
    return response


def _error_page(request: Request, exc: ServiceError) -> HTMLResponse:
    return _page(request, "error.html", {"detail": exc.detail, "errors": exc.error_dicts(),
                                         "status": exc.status_code}, status=exc.status_code)


@router.get("/static/{name}")
def static(name: str):
    if name not in STATIC:
        return Response("not found", status_code=404, headers=SECURITY_HEADERS)
    headers = {**SECURITY_HEADERS, "Cache-Control": "public, max-age=3600"}
    return Response((HERE / "static" / name).read_bytes(), media_type=STATIC[name], headers=headers)


@router.get("/favicon.ico")
def favicon_ico():
    headers = {**SECURITY_HEADERS, "Cache-Control": "public, max-age=86400"}
    return Response(favicon.ico(), media_type="image/vnd.microsoft.icon", headers=headers)


@router.get("/favicon.svg")
def favicon_svg():
    headers = {**SECURITY_HEADERS, "Cache-Control": "public, max-age=86400"}
    return Response(favicon.svg(), media_type="image/svg+xml", headers=headers)


@router.get("/", response_class=HTMLResponse)
def index(request: Request):
    # Whoever opens a board next finds it built: start (not wait for) the default boards.
    return _page(request, "index.html", {"challenges": warm_boards(_runtime(request))})


def warm_boards(runtime) -> list[dict]:
    """Build every challenge's default boards in the background (at start-up and on the index
    page), so that even the first visitor of a board gets it without waiting for the build;
    returns the challenges."""
    with runtime.db.read_session() as session:
        challenges = catalog.list_challenges(session)
    for c in challenges:
        for t in c["tasks"]:
            for split in t["splits"]:
                BOARDS.prefetch(runtime, c["slug"], t["task"], split, _render_board)
    return challenges


@router.get("/challenges/{challenge}", response_class=HTMLResponse)
def challenge_page(request: Request, challenge: str, task: str | None = None, split: str | None = None,
                   sort: str | None = None, rows: str | None = None):
    started = time.perf_counter()
    rt = _runtime(request)
    try:
        with rt.db.read_session() as session:
            boards = sorted(available_tasks(session, challenge), key=lambda ts: (ts[0], ts[1] != "test", ts[1]))
            titles = {c["slug"]: c["title"] for c in catalog.list_challenges(session)} if not boards else {}
        if not boards:
            raise NotFound(f"no challenge {challenge!r} with leaderboards" if challenge not in titles
                           else f"challenge {challenge!r} has no tasks yet")
        task = task or boards[0][0]
        split = split or next((s for t, s in boards if t == task and s == "test"), None) or \
            next((s for t, s in boards if t == task), "test")
        if (task, split) not in boards:
            raise NotFound(f"no leaderboard {challenge}/{task}/{split}",
                           [catalog_problem(task, split, boards)])
        section, fresh = BOARDS.section(rt, challenge, task, split, sort, rows, _render_board)
    except ServiceError as exc:
        return _error_page(request, exc)
    return _page(request, "challenge.html", {"challenge": challenge, "boards": boards, "board": section.board,
                                             "section_html": Markup(section.html), "fresh": fresh,
                                             "footer": TASKS[task].footer},
                 started=started)


def _render_board(board) -> str:
    return templates.get_template("_board.html").render(challenge=board.challenge, board=board)


def catalog_problem(task, split, boards):
    from evaluator.errors import Problem

    return Problem("query", "task/split", f"{task}/{split}", "one of " + ", ".join(f"{t}/{s}" for t, s in boards))


def _view(request: Request, submission_id: int) -> dict:
    rt = _runtime(request)
    return submissions.submission_view(rt.db, submission_id, page_principal(rt, request))


@router.get("/submissions/{submission_id}/status")
def submission_status(request: Request, submission_id: int):
    """What the page's script polls while a submission is queued or running."""
    try:
        view = _view(request, submission_id)
    except ServiceError as exc:
        return Response(orjson.dumps({"detail": exc.detail}), status_code=exc.status_code,
                        media_type="application/json", headers=SECURITY_HEADERS)
    return Response(orjson.dumps({"id": view["id"], "status": view["status"]}), media_type="application/json",
                    headers={**SECURITY_HEADERS, "Cache-Control": "no-store"})


@router.get("/submissions/{submission_id}", response_class=HTMLResponse)
def submission_page(request: Request, submission_id: int):
    try:
        view = _view(request, submission_id)
    except ServiceError as exc:
        return _error_page(request, exc)
    results = view["results"] or {}
    task_spec = TASKS[view["task"]]
    if task_spec.is_3d:
        return _submission_page_3d(request, view, results)
    block_name = task_spec.result_block
    block = results.get(block_name) or {}
    metric_tables = _metric_tables(block)
    headline = task_spec.per_joint
    summary = summarize(results) if results else None
    figures = {}
    if headline in block:
        figures["joints"] = plots.bars([plots.Bar(j, block[headline].get(j)) for j in JOINT_NAMES],
                                       title=f"Per-joint {headline.upper()}", value_label=f"{headline.upper()} (%)",
                                       kind="joints")
    if summary and summary.curve:
        c = summary.curve
        best = c.thresholds.index(c.best_threshold) if c.best_threshold in c.thresholds else -1
        figures["threshold"] = plots.curves([plots.Series(view["method_name"], c.thresholds, c.mota, best)],
                                            title="MOTA vs person-score threshold", x_label="score threshold",
                                            y_label="MOTA (%)")
    if summary and summary.per_sequence:
        ranked = sorted(summary.per_sequence.items(), key=lambda kv: (kv[1] is None, kv[1]))
        figures["difficulty"] = plots.bars([plots.Bar(n, v) for n, v in ranked[:20]],
                                           title="Hardest sequences of this submission",
                                           value_label=f"{summary.sequence_metric.upper()} (%)", kind="difficulty")
    per_sequence = []
    for name, blocks in sorted((results.get("per_sequence") or {}).items()):
        seq_block = blocks.get(block_name) or {}
        per_sequence.append((name, {m: (seq_block.get(m) or {}).get("total") for m, _ in metric_tables}))
    return _page(request, "submission.html", {
        "view": view, "block": block, "metric_tables": metric_tables, "summary": summary,
        "per_sequence": per_sequence, "joint_names": JOINT_NAMES, "columns": COLUMNS,
        "figures": {k: Markup(v) for k, v in figures.items()}, "terminal": view["status"] in TERMINAL_STATUSES,
        "footer": task_spec.footer})


def _tables_3d(node: dict, joints: tuple[str, ...], prefix: str = "") -> list[tuple[str, dict]]:
    """(dotted metric key, {joint: value, "total"}) of every per-joint metric of a 3D result
    (``mpjpe``, ``epe3d_mean.root_relative``, ...), in the evaluator's order."""
    out = []
    for key, value in node.items():
        if key == "per_sequence" or not isinstance(value, dict):
            continue
        name = f"{prefix}{key}"
        if "total" in value and all(j in value for j in joints) and not any(isinstance(v, (dict, list)) for v in value.values()):
            out.append((name, value))
        else:
            out += _tables_3d(value, joints, f"{name}.")
    return out


def _submission_page_3d(request: Request, view: dict, results: dict) -> HTMLResponse:
    """A body-3d / hand-3d submission: every per-joint metric of the evaluator's result, per
    sequence totals, the per-joint and sequence-difficulty bars; nothing recomputed."""
    task = view["task"]
    task_spec = TASKS[task]
    joints = tasks3d.joint_names(task, results) if results else ()
    metric_tables = _tables_3d(results, joints) if results else []
    figures = {}
    stored = task_spec.metric(task_spec.per_joint).stored
    table = dict(metric_tables).get(stored)
    if table:
        figures["joints"] = plots.bars([plots.Bar(j, table.get(j)) for j in joints], title=f"Per-joint {stored}",
                                       value_label=f"{stored} (mm)", kind="joints")
    summary = summarize(results) if results else None
    if summary and summary.per_sequence:
        ranked = sorted(summary.per_sequence.items(), key=lambda kv: (kv[1] is None, -(kv[1] or 0.0)))
        figures["difficulty"] = plots.bars([plots.Bar(n, v) for n, v in ranked[:20]],
                                           title="Hardest sequences of this submission (largest error first)",
                                           value_label=f"{stored} (mm)", kind="difficulty")
    per_sequence = []
    for name, seq in sorted((results.get("per_sequence") or {}).items()):
        per_sequence.append((name, {m: v.get("total") for m, v in _tables_3d(seq, joints)}))
    unit = "errors in mm (EPE2D in px), PCK in %, AUC as a fraction"
    return _page(request, "submission.html", {
        "view": view, "block": results, "metric_tables": metric_tables, "summary": None,
        "per_sequence": per_sequence, "joint_names": joints, "columns": (),
        "joint_caption": f"Per-joint values ({unit}); Total is over all joints of all matched "
                         f"{'hands' if task == 'hand-3d' else 'poses'}.",
        "sequence_caption": f"Each sequence evaluated on its own (Total over joints; {unit}).",
        "figures": {k: Markup(v) for k, v in figures.items()}, "terminal": view["status"] in TERMINAL_STATUSES,
        "footer": task_spec.footer})


def _metric_tables(block: dict) -> list[tuple[str, dict]]:
    """(metric, {joint: value, ..., "total", column groups}) for every per-joint metric of a result block."""
    out = []
    for metric, per_joint in block.items():
        if isinstance(per_joint, dict) and "total" in per_joint and all(j in per_joint for j in JOINT_NAMES) \
                and all(not isinstance(v, dict) for v in per_joint.values()):
            groups = column_values(per_joint)
            out.append((metric, {**per_joint, **dict(zip(COLUMNS, groups[:-1]))}))
    return out


# --- token form -------------------------------------------------------------------------------

@router.get("/token", response_class=HTMLResponse)
def token_form(request: Request):
    rt = _runtime(request)
    principal = page_principal(rt, request)
    own = team_submissions(rt.db, principal.team_id) if principal else []
    return _page(request, "token.html", {"own": own, "errors": []})


@router.post("/token")
def token_submit(request: Request, token: Annotated[str, Form()] = ""):
    rt = _runtime(request)
    try:
        check_token(rt, token.strip())
    except Unauthorized as exc:
        found = "an empty token" if not token.strip() else "an unknown or revoked token"
        errors = [{"file": "form", "path": "token", "found": found,
                   "expected": "an API token issued by `posetrack-server create-user` (pt_...)"}]
        return _page(request, "token.html", {"own": [], "principal": None, "detail": exc.detail, "errors": errors},
                     status=401)
    response = RedirectResponse("/token", status_code=303)
    response.set_cookie(COOKIE, token.strip(), httponly=True, samesite="strict", path="/",
                        secure=request.url.scheme == "https", max_age=30 * 24 * 3600)
    response.headers.update(SECURITY_HEADERS)
    return response


@router.post("/token/clear")
def token_clear():
    response = RedirectResponse("/token", status_code=303)
    response.delete_cookie(COOKIE, path="/")
    response.headers.update(SECURITY_HEADERS)
    return response


# --- upload form ------------------------------------------------------------------------------

def _submit_context(request: Request, challenge: str) -> dict:
    with _runtime(request).db.read_session() as session:
        boards = sorted(available_tasks(session, challenge))
    if not boards:
        raise NotFound(f"no challenge {challenge!r} with tasks")
    return {"challenge": challenge, "boards": boards, "errors": [], "detail": None, "form": {}}


@router.get("/challenges/{challenge}/submit", response_class=HTMLResponse)
def submit_form(request: Request, challenge: str):
    try:
        context = _submit_context(request, challenge)
    except ServiceError as exc:
        return _error_page(request, exc)
    return _page(request, "submit.html", context)


@router.post("/challenges/{challenge}/submit", response_class=HTMLResponse)
def submit_upload(request: Request, challenge: str, file: Annotated[UploadFile | None, File()] = None,
                  board: Annotated[str, Form()] = "", method_name: Annotated[str, Form()] = "",
                  description: Annotated[str, Form()] = "", paper_url: Annotated[str, Form()] = "",
                  code_url: Annotated[str, Form()] = "", extra_data: Annotated[str, Form()] = "",
                  public: Annotated[bool, Form()] = False):
    """The same service call as ``POST /api/v1/.../submissions``: on any problem the form comes
    back with the API's detail and its file / path / found / expected list."""
    rt = _runtime(request)
    form = {"board": board, "method_name": method_name, "description": description, "paper_url": paper_url,
            "code_url": code_url, "extra_data": extra_data, "public": public}
    try:
        context = _submit_context(request, challenge)
    except ServiceError as exc:
        return _error_page(request, exc)
    context["form"] = form
    try:
        principal = page_principal(rt, request)
        if principal is None:
            raise Unauthorized("sign in with your API token first (the token form sets a cookie)")
        task, _, split = board.partition("/")
        if (task, split) not in context["boards"]:
            from evaluator.errors import Problem

            raise InvalidUpload("unknown leaderboard", [Problem("form", "board", repr(board), "one of " + ", ".join(
                f"{t}/{s}" for t, s in context["boards"]))])
        if file is None or not file.filename:
            from evaluator.errors import Problem

            raise InvalidUpload("no file", [Problem("form", "file", "nothing", "a .zip of per-sequence JSON files or one .json")])
        rt.limiter.check(f"user:{principal.user_id}")
        with rt.db.read_session() as session:
            ref = catalog.find_split(session, challenge, task, split)
        card = submissions.MethodCard(method_name, description, paper_url, code_url, extra_data, public)
        submission_id = submissions.create_submission(rt.db, rt.settings, rt.dispatcher, principal, ref, file.file,
                                                      file.filename, card)
    except ServiceError as exc:
        context.update(detail=exc.detail, errors=exc.error_dicts())
        return _page(request, "submit.html", context, status=exc.status_code)
    response = RedirectResponse(f"/submissions/{submission_id}", status_code=303)
    response.headers.update(SECURITY_HEADERS)
    return response
