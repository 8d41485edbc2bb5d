"""The viser server inside the app's process, and one session per browser tab.

:class:`ViewerServer` starts viser on ``127.0.0.1`` at an ephemeral port (never
reachable from outside the machine). Browsers never talk to it directly: the relay
(:mod:`app.viewer.relay`) authenticates them, asks :meth:`ViewerServer.issue_ticket` for
a one-time ticket bound to the user and the sample, and opens its upstream websocket at
``/ticket/<ticket>``. A connection without a valid, fresh ticket (a local process going
around the relay) is closed before it gets a scene or a GUI. Everything is per client
(``client.scene`` / ``client.gui``); the shared scene stays empty, so no tab ever sees
another's sample or controls.

viser's share feature (a public tunnel through share.viser.studio) is off: the share
button is hidden, its request handlers are removed and ``request_share_url`` refuses;
the relay also drops share messages before they reach viser.

:class:`ClientSession` builds a tab's GUI (sample selector, layer toggles, point size,
point budget, colour mode and error range, layout, prior and its alignment request:
method, seed, glass mask, with the options a deep link carried) and, for reviewers only,
accept / reject. The panel states the request, whether the glass mask was used and the
prior's AbsRel against the GT (the compare page's numbers for the same request). The
role is checked again on the server, from the database, when such a button is pressed;
an annotator's (or a demoted reviewer's) press is refused and changes nothing.

An open tab follows the data: every ``refresh_s`` seconds the server compares each
tab's sample version with the database and shows the sample again when an annotation
was saved meanwhile (the camera stays where it is); "Reload" does it at once.
"""

from __future__ import annotations

import contextlib
import io
import logging
import secrets
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, cast

from app.models import STATUS_LABELS
from app.services.users import UserInfo
from glassrecon_core.alignment import METHODS, Method
from glassrecon_core.alignment.request import MAX_SEED, AlignRequest
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.provenance import gt_source

from .backend import REVIEW_ROLES, SampleInfo, ViewerBackend
from .scene import (
    DEFAULT_BUDGET,
    SampleScene,
    SceneView,
    ViewOptions,
    build_sample_scene,
    default_point_size,
    read_frame_uncertainty,
)

if TYPE_CHECKING:
    import viser
    from viser import ClientHandle

__all__ = ["ALIGN_METHODS", "NO_REASON", "TICKET_PATH", "ClientSession", "Ticket", "ViewerServer",
           "review_reasons"]

log = logging.getLogger("glassrecon.viewer")

#: Upstream websocket path prefix of the relay's connections: ``/ticket/<ticket>``.
TICKET_PATH = "/ticket/"
_NO_PRIOR = "(none)"
#: The reject-reason dropdown's first entry: no reason chosen yet.
NO_REASON = "(choose a reason)"
#: The methods of the Alignment dropdown: the registry's (a live view; built when a
#: client's GUI is built, so a method registered before that is offered).
ALIGN_METHODS: Sequence[Method] = METHODS
_LAYOUT_LABELS = {"overlay": "overlay", "side by side": "side_by_side"}
_COLOR_LABELS = {"RGB": "rgb", "error vs GT": "error", "uncertainty (corrected depth)": "uncertainty"}
MAX_BUDGET = 2_000_000
#: viser's accent in the 3D view: the app's (static/css/app.css --accent, #4ea1ff)
BRAND_COLOR = (78, 161, 255)
MIN_BUDGET = 10_000


def review_reasons() -> tuple[str, ...]:
    """The rejection reasons the review page offers (app.services.reviews)."""
    from app.services.reviews import REJECT_REASONS

    return tuple(REJECT_REASONS)


@dataclass(frozen=True)
class Ticket:
    """A one-time pass from the relay: who connects, to which sample, until when, and
    the prior and alignment request to show."""

    user: UserInfo
    stem: str | None
    expires: float
    prior: str | None = None
    request: AlignRequest | None = None


class ViewerServer:
    """viser on 127.0.0.1 (ephemeral port) with per-client sessions; see the module docstring.

    backend: where samples, priors, users and reviews come from. budget: default point
    budget per cloud. ticket_ttl_s: how long a ticket stays usable. refresh_s: how often
    open tabs are checked for a newer sample version (None: never).
    """

    def __init__(
        self,
        backend: ViewerBackend,
        *,
        budget: int = DEFAULT_BUDGET,
        ticket_ttl_s: float = 30.0,
        label: str = "GlassRecon 3D",
        refresh_s: float | None = 2.0,
    ) -> None:
        self.backend = backend
        self.budget = budget
        self.ticket_ttl_s = ticket_ttl_s
        self.label = label
        self.refresh_s = refresh_s
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None
        self._lock = threading.Lock()
        self._viser: viser.ViserServer | None = None
        self._tickets: dict[str, Ticket] = {}
        self._admitted: dict[int, Ticket] = {}
        self._sessions: dict[int, ClientSession] = {}
        self._ready: dict[int, threading.Event] = {}

    # -------------------------------------------------------------- lifecycle

    @property
    def running(self) -> bool:
        return self._viser is not None

    def start(self) -> None:
        """Start viser (idempotent, thread-safe)."""
        with self._lock:
            if self._viser is not None:
                return
            try:
                import viser
            except ModuleNotFoundError as exc:  # pragma: no cover - viser is a dependency
                raise RuntimeError(f"the 3D view needs viser: pip install viser ({exc})") from None
            # viser prints a banner with its (unauthenticated, local) address: keep it quiet.
            with contextlib.redirect_stdout(io.StringIO()):
                srv = viser.ViserServer(host="127.0.0.1", port=0, label=self.label, verbose=False)
            _disable_share(srv)
            # the app's dark theme and its accent (static/css/app.css --accent)
            srv.gui.configure_theme(show_share_button=False, show_logo=False,
                                    control_width="medium", dark_mode=True,
                                    brand_color=BRAND_COLOR)
            srv.scene.set_up_direction("-y")
            # Points are flat-shaded: the default environment map only costs the browser
            # a slow start (its canvas stays faded until the map is processed).
            srv.scene.configure_environment_map(hdri=None)
            srv._websock_server.on_client_connect(self._admit)
            srv.on_client_connect(self._on_connect)
            srv.on_client_disconnect(self._on_disconnect)
            self._viser = srv
            if self.refresh_s is not None:
                self._stop.clear()
                self._watcher = threading.Thread(target=self._watch, name="glassrecon-viewer-refresh",
                                                 daemon=True)
                self._watcher.start()
            log.info("3D view: viser on 127.0.0.1:%d (reached through /viser)", srv.get_port())

    def stop(self) -> None:
        """Stop viser and forget every session (idempotent)."""
        with self._lock:
            srv, self._viser = self._viser, None
            self._tickets.clear()
            self._admitted.clear()
            self._sessions.clear()
            watcher, self._watcher = self._watcher, None
        self._stop.set()
        if watcher is not None and watcher is not threading.current_thread():
            watcher.join(5.0)
        if srv is not None:
            with contextlib.redirect_stdout(io.StringIO()):
                srv.stop()

    @property
    def viser(self) -> viser.ViserServer:
        """The running viser server (started on first use)."""
        self.start()
        assert self._viser is not None
        return self._viser

    @property
    def port(self) -> int:
        """viser's port on 127.0.0.1 (started on first use)."""
        return self.viser.get_port()

    # ----------------------------------------------------------------- tickets

    def _watch(self) -> None:
        """Show a tab's sample again when its version changed (module docstring)."""
        assert self.refresh_s is not None
        while not self._stop.wait(self.refresh_s):
            for session in self.sessions().values():
                try:
                    session.refresh_if_changed()
                except Exception:  # one broken tab must not stop the others
                    log.exception("3D view: refreshing a tab failed")

    def issue_ticket(
        self, user: UserInfo, stem: str | None, *, prior: str | None = None,
        request: AlignRequest | None = None,
    ) -> str:
        """A one-time ticket for ``user`` opening ``stem`` (None: the first sample), with
        the ``prior`` aligned as ``request`` says switched on when given."""
        now = time.monotonic()
        ticket = secrets.token_urlsafe(24)
        with self._lock:
            for k in [k for k, t in self._tickets.items() if t.expires < now]:
                del self._tickets[k]
            self._tickets[ticket] = Ticket(user=user, stem=stem, expires=now + self.ticket_ttl_s,
                                           prior=prior, request=request)
        return ticket

    def upstream_url(self, ticket: str) -> str:
        """Websocket URL of viser for the relay's connection with ``ticket``."""
        return f"ws://127.0.0.1:{self.port}{TICKET_PATH}{ticket}"

    def _take_ticket(self, path: str) -> Ticket | None:
        if not path.startswith(TICKET_PATH):
            return None
        key = path[len(TICKET_PATH):].partition("?")[0]
        with self._lock:
            t = self._tickets.pop(key, None)
        if t is None or t.expires < time.monotonic():
            return None
        return t

    async def _admit(self, conn: Any) -> None:
        """viser-level hook on every new websocket: keep it only with a valid ticket."""
        srv = self._viser
        if srv is None:
            return
        # viser does not hand the request to its callbacks; its live-connection table
        # (private, viser 1.1) has it. A missing entry counts as no ticket.
        connection = srv._websock_server._live_connections.get(conn.client_id)
        path = getattr(getattr(connection, "request", None), "path", "") or ""
        ticket = self._take_ticket(path)
        if ticket is None:
            log.warning("3D view: refused a viser connection without a valid ticket")
            if connection is not None:
                await connection.close(1008, "not authenticated")
            return
        with self._lock:
            self._admitted[conn.client_id] = ticket
            self._ready[conn.client_id] = threading.Event()

    # ---------------------------------------------------------------- sessions

    def sessions(self) -> dict[int, ClientSession]:
        """The live sessions by viser client id (a copy)."""
        with self._lock:
            return dict(self._sessions)

    def wait_session(self, client_id: int, timeout: float = 10.0) -> ClientSession | None:
        """The session of ``client_id`` once its first scene is shown (tests, tools)."""
        with self._lock:
            ev = self._ready.get(client_id)
        if ev is None or not ev.wait(timeout):
            return None
        return self.sessions().get(client_id)

    def _on_connect(self, client: ClientHandle) -> None:
        with self._lock:
            ticket = self._admitted.pop(client.client_id, None)
            ready = self._ready.get(client.client_id)
        if ticket is None:  # not admitted (closed already)
            return
        session = ClientSession(self, client, ticket.user)
        with self._lock:
            self._sessions[client.client_id] = session
        try:
            session.open(ticket.stem, prior=ticket.prior, request=ticket.request)
        finally:
            if ready is not None:
                ready.set()

    def _on_disconnect(self, client: ClientHandle) -> None:
        with self._lock:
            self._sessions.pop(client.client_id, None)
            self._admitted.pop(client.client_id, None)
            self._ready.pop(client.client_id, None)


def _disable_share(srv: viser.ViserServer) -> None:
    """Turn viser's share tunnel off for good (see the module docstring)."""
    from viser import _messages

    ws = srv._websock_server
    for cls in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        ws._incoming_handlers.pop(cls, None)

    def refuse(verbose: bool = True) -> str | None:
        log.warning("3D view: a share URL was requested and refused (sharing is off)")
        return None

    srv.request_share_url = refuse  # type: ignore[method-assign]


class ClientSession:
    """One browser tab: its user, its sample, its GUI and its scene."""

    def __init__(self, server: ViewerServer, client: ClientHandle, user: UserInfo) -> None:
        self.server = server
        self.client = client
        self.user = user
        self.view = SceneView(client.scene)
        self.stem: str | None = None
        self.info: SampleInfo | None = None
        self.scene: SampleScene | None = None
        self.budget = server.budget
        self.prior: str | None = None
        #: how the prior is aligned (method, space, seed, glass mask, options)
        self.request = AlignRequest()
        self.events: list[str] = []  # what happened, for tests and the status line
        self._lock = threading.RLock()
        self._gui: dict[str, Any] = {}
        self._syncing = False
        self._prior_linked = False

    @property
    def may_review(self) -> bool:
        """Whether this tab shows accept / reject (the role when it connected)."""
        return self.user.role in REVIEW_ROLES

    # ------------------------------------------------------------------- build

    def open(self, stem: str | None, *, prior: str | None = None,
             request: AlignRequest | None = None) -> None:
        """Build the GUI and show ``stem`` (or the first sample); with ``prior`` (aligned
        as ``request`` says), that prior's aligned cloud is switched on."""
        with self._lock:
            samples = self.server.backend.samples()
            stems = [s.stem for s in samples]
            if stem is None or stem not in stems:
                if stem is not None and self.server.backend.sample_info(stem) is not None:
                    stems.insert(0, stem)
                else:
                    if stem is not None:
                        self._note(f"no sample named {stem!r}")
                    stem = stems[0] if stems else None
            priors = self.server.backend.priors()
            wanted = prior if prior in priors else None
            if prior is not None and wanted is None:
                self._note(f"no prior named {prior!r}")
            self.prior = wanted or (priors[0] if priors else None)
            self._prior_linked = wanted is not None
            if request is not None:
                self.request = request
            self._build_gui(stems, priors, stem)
            if wanted is not None:
                self._gui["prior_on"].value = True
            if stem is not None:
                self._guarded(lambda: self.show(stem))

    def _build_gui(self, stems: list[str], priors: list[str], stem: str | None) -> None:
        gui = self.client.gui
        g = self._gui
        g["who"] = gui.add_markdown(f"Signed in as **{self.user.name}** ({self.user.role})")
        g["sample"] = gui.add_dropdown("Sample", stems or ["(no samples)"],
                                       initial_value=stem or (stems[0] if stems else "(no samples)"))
        g["status"] = gui.add_markdown("")
        # the alignment request, the glass mask statement and the prior's AbsRel: always shown
        g["align_info"] = gui.add_markdown("")
        g["note"] = gui.add_markdown("")
        g["reload"] = gui.add_button("Reload", color="gray", hint="show the sample as saved now")
        if self.may_review:
            with gui.add_folder("Review"):
                # nothing is pre-selected: a rejection needs a reason the reviewer chose
                g["reason"] = gui.add_dropdown("Reject reason", [NO_REASON, *review_reasons()],
                                               initial_value=NO_REASON)
                g["comment"] = gui.add_text("Comment", "")
                g["accept"] = gui.add_button("Accept", color="green")
                g["reject"] = gui.add_button("Reject", color="red")
                g["accept"].on_click(lambda _e: self.review("accept"))
                g["reject"].on_click(lambda _e: self.review("reject"))
        with gui.add_folder("Layers"):
            g["raw"] = gui.add_checkbox("Raw sensor", True)
            g["gt"] = gui.add_checkbox("Ground truth", True)
            g["prior_on"] = gui.add_checkbox("Prior", False)
            g["planes"] = gui.add_checkbox("Pane planes", True)
            g["clicks"] = gui.add_checkbox("Clicked points", True)
            g["camera"] = gui.add_checkbox("Camera", True)
            g["layout"] = gui.add_dropdown("Layout", list(_LAYOUT_LABELS), initial_value="overlay")
        with gui.add_folder("Points"):
            g["color"] = gui.add_dropdown("Colour by", list(_COLOR_LABELS), initial_value="RGB")
            g["error_max"] = gui.add_slider("Error / uncertainty range (m)", min=0.005, max=1.0, step=0.005,
                                            initial_value=0.1)
            g["size"] = gui.add_slider("Point size (mm)", min=0.5, max=50.0, step=0.5,
                                       initial_value=5.0)
            g["budget"] = gui.add_slider("Point budget", min=MIN_BUDGET, max=MAX_BUDGET,
                                         step=10_000, initial_value=min(max(self.budget, MIN_BUDGET),
                                                                        MAX_BUDGET))
        with gui.add_folder("Prior", expand_by_default=self._prior_linked):
            g["prior"] = gui.add_dropdown("Prior", [_NO_PRIOR, *priors],
                                          initial_value=self.prior or _NO_PRIOR)
            g["method"] = gui.add_dropdown("Alignment", list(ALIGN_METHODS),
                                           initial_value=self.request.method)
            g["use_mask"] = gui.add_checkbox("Use glass mask", self.request.use_mask,
                                             hint="give the glass mask to the aligner (its pixels "
                                                  "are left out of the fit); off: blind, as published. "
                                                  "planes † always uses it for its pane planes")
            g["seed"] = gui.add_number("Seed", self.request.seed, min=0, max=MAX_SEED, step=1)

        g["sample"].on_update(lambda _e: self._guarded(lambda: self.show(str(g["sample"].value))))
        for key in ("raw", "gt", "prior_on", "planes", "clicks", "camera", "layout", "color",
                    "error_max", "size"):
            g[key].on_update(lambda _e: self._guarded(self.apply_options))
        g["budget"].on_update(lambda _e: self._guarded(self._rebuild))
        g["prior"].on_update(lambda _e: self._guarded(self._rebuild))
        for key in ("method", "use_mask", "seed"):
            g[key].on_update(lambda _e: self._guarded(self._request_changed))
        g["reload"].on_click(lambda _e: self._guarded(self._rebuild))

    def _guarded(self, fn: Any) -> None:
        if self._syncing:
            return
        try:
            fn()
        except GlassReconError as exc:
            self._note(str(exc))

    def options(self) -> ViewOptions:
        """The view options the GUI currently asks for."""
        g = self._gui
        return ViewOptions(
            layers={"raw": bool(g["raw"].value), "gt": bool(g["gt"].value),
                    "prior": bool(g["prior_on"].value)},
            show_planes=bool(g["planes"].value), show_clicks=bool(g["clicks"].value),
            show_camera=bool(g["camera"].value),
            color_mode=cast(Literal["rgb", "error", "uncertainty"], _COLOR_LABELS[str(g["color"].value)]),
            error_max_m=float(g["error_max"].value),
            point_size_m=float(g["size"].value) / 1000.0,
            layout=cast(Literal["overlay", "side_by_side"], _LAYOUT_LABELS[str(g["layout"].value)]),
        )

    # ----------------------------------------------------------------- actions

    def show(self, stem: str) -> None:
        """Load ``stem`` and show it (keeps the view options). While it loads the status
        line and a notification say so; the status line with the point counts is sent
        before the clouds, and the panes before the points (scene.SceneView.show)."""
        with self._lock:
            backend = self.server.backend
            info = backend.sample_info(stem)
            if info is None:
                self._note(f"no sample named {stem!r}")
                return
            loading = self._loading(stem)
            try:
                self._show(stem, info)
            finally:
                with contextlib.suppress(Exception):  # the tab may be gone
                    if loading is not None:
                        loading.remove()

    def _loading(self, stem: str) -> Any:
        """Say that ``stem`` is loading (status line, a notification with a spinner);
        returns the notification (None when the tab is gone)."""
        self._gui["status"].content = f"Loading **{stem}** (depth, clouds and pane planes)…"
        try:
            return self.client.add_notification("Loading", f"Loading {stem}…", loading=True,
                                                with_close_button=False)
        except Exception:  # noqa: BLE001 - the tab may be gone
            return None

    def _show(self, stem: str, info: SampleInfo) -> None:
        with self._lock:
            backend = self.server.backend
            sample = backend.load(stem)
            prior_name = str(self._gui["prior"].value)
            prior = backend.load_prior(stem, prior_name) if prior_name != _NO_PRIOR else None
            root = getattr(backend, "root", None)  # the dataset's, for the GT's provenance
            scene = build_sample_scene(sample, budget=self.budget, prior=prior,
                                       request=self.request,
                                       gt_provenance="unknown" if root is None else gt_source(root, stem),
                                       uncertainty_m=read_frame_uncertainty(root, stem, sample.shape))
            first = self.scene is None
            resize = first or (self.scene is not None and
                               (self.scene.stem, self.scene.stride) != (stem, scene.stride))
            self.stem, self.info, self.scene = stem, info, scene
            self._sync(sample_value=stem,
                       size_mm=default_point_size(scene) * 1000.0 if resize else None)
            self._status()  # the counts before the clouds themselves
            self.view.show(scene, self.options())
            if first:
                self._place_camera(scene)
            self.events.append(f"show {stem}")

    def _rebuild(self) -> None:
        with self._lock:
            self.budget = int(self._gui["budget"].value)
            if self.stem is not None:
                self.show(self.stem)

    def _request_changed(self) -> None:
        """The GUI's method, glass mask or seed changed: a new request (options are kept
        while the method stays), then the prior is aligned again."""
        with self._lock:
            g = self._gui
            method = cast(Method, str(g["method"].value))
            seed = int(g["seed"].value)
            r = self.request
            self.request = AlignRequest(
                method=method, space=r.space, seed=seed, use_mask=bool(g["use_mask"].value),
                options=r.options if method == r.method else {})
            self._rebuild()

    def refresh_if_changed(self) -> bool:
        """Show the sample again when its version in the database differs from the one
        shown (an annotation saved meanwhile); update the status line when only its
        status changed. Returns True when the sample was shown again."""
        with self._lock:
            if self.stem is None or self.info is None:
                return False
            now = self.server.backend.sample_info(self.stem)
            if now is None or now == self.info:
                return False
            if now.version != self.info.version:
                self.events.append(f"refresh {self.stem} (version {now.version})")
                self._guarded(lambda: self.show(str(self.stem)))
                return True
            self.info = now
            self._status()
            return False

    def apply_options(self) -> None:
        with self._lock:
            old = self.view.options
            self.view.set_options(self.options())
            new = self.view.options
            if self.scene is not None and (old.layout, old.layers) != (new.layout, new.layers) and (
                "side_by_side" in (old.layout, new.layout)
            ):
                self._place_camera(self.scene)

    def review(self, decision: Literal["accept", "reject"]) -> bool:
        """Accept or reject the shown sample, if the user's current role allows it.
        Returns True when recorded; a refusal or a conflict is shown and changes nothing."""
        with self._lock:
            backend = self.server.backend
            now = backend.current_user(self.user)
            if now is None or now.role not in REVIEW_ROLES:
                role = now.role if now is not None else "no active account"
                msg = f"refused: your role ({role}) may not review; it needs reviewer or admin"
                log.warning("3D view: %s tried to %s %s: %s", self.user.name, decision, self.stem, msg)
                self.events.append(f"refused {decision}")
                self._note(msg, title="Refused", color="red")
                return False
            if self.stem is None:
                return False
            g = self._gui
            reason = str(g["reason"].value) if decision == "reject" and "reason" in g else None
            if decision == "reject" and reason in (None, NO_REASON):
                self.events.append("reject without a reason")
                self._note("choose a reason to reject first", title="Choose a reason",
                           color="yellow")
                return False
            comment = (str(g["comment"].value).strip() or None) if "comment" in g else None
            try:
                result = backend.review(self.stem, decision=decision, reason=reason, comment=comment,
                                        version=self.info.version if self.info else None, user=now)
            except Exception as exc:  # app errors (409 wrong state, 422) are shown, not raised
                from app.errors import AppError

                if not isinstance(exc, AppError | GlassReconError):
                    raise
                self.events.append(f"failed {decision}")
                self._note(str(exc), title="Not recorded", color="yellow")
                return False
            self.info = backend.sample_info(self.stem)
            self.events.append(f"{decision}ed {self.stem}")
            self._status()
            now_status = str(result.get("status"))
            self._note(f"{self.stem} is now {STATUS_LABELS.get(now_status, now_status).lower()}",
                       title="Review recorded",
                       color="green")
            return True

    # ------------------------------------------------------------------ helpers

    def _sync(self, *, sample_value: str, size_mm: float | None) -> None:
        """Set GUI values from the server without triggering their callbacks."""
        self._syncing = True
        try:
            g = self._gui
            if g["sample"].value != sample_value:
                g["sample"].value = sample_value
            if size_mm is not None:
                g["size"].value = float(min(max(round(size_mm * 2) / 2, 0.5), 50.0))
        finally:
            self._syncing = False

    def _status(self) -> None:
        sc, info = self.scene, self.info
        if sc is None or info is None:
            return
        counts = ", ".join(f"{c.name} {c.cloud.size:,}" for c in sc.clouds)
        text = (f"**{sc.stem}**: {STATUS_LABELS.get(info.status, info.status)} (version {info.version})  \n"
                f"points: {counts} (stride {sc.stride}); panes: {len(sc.panes)}")
        if sc.notes:
            text += "  \n" + "  \n".join(f"_{n}_" for n in sc.notes)
        self._gui["status"].content = text
        if sc.prior_score is not None:
            align_text = sc.prior_score.text()
        else:
            align_text = (f"{self.request.describe()}; no aligned prior shown" if self.prior
                          else "no prior for this dataset")
        self._gui["align_info"].content = align_text

    def _note(self, text: str, *, title: str = "3D view", color: Any = None) -> None:
        self.events.append(text)
        if "note" in self._gui:
            self._gui["note"].content = f"_{text}_"
        with contextlib.suppress(Exception):  # the tab may be gone
            self.client.add_notification(title, text, auto_close_seconds=8.0, color=color)

    def _place_camera(self, scene: SampleScene) -> None:
        """Look at the shown clouds from above, behind and right of the sensor (a little to
        the right of their centre: the GUI panel covers the right of the view)."""
        z = scene.median_depth_m
        cx, n = self.view.view_span()
        back = 1.0 + 0.55 * (n - 1)
        look = (cx + 0.12 * z + 0.25 * z * (n - 1), 0.0, 0.8 * z)
        cam = self.client.camera
        with self.client.atomic():
            cam.up_direction = (0.0, -1.0, 0.0)
            cam.position = (look[0] + 0.13 * z * back, -0.25 * z * back, look[2] - 1.1 * z * back)
            cam.look_at = look

