"""The explorer's web page: a Dash app over an :class:`ExplorerSession`.

Left, the latent plane: the GPLVM's confidence as a heat map (with its colorbar), the
training latents of each demonstration, the pointer and the synthesised latent path. Right,
the body in 3-D (Plotly ``Scatter3d``): its stick figure at the decoded pose and the path of
its tip (end effector or punching hand). Pointing at the latent plane (hover or click; moving
the mouse drags the pose along) decodes that point; "Synthesise" fits the DMP to the chosen
demonstration, modulates it with the start/goal (or amplitude/baseline) fields and plays the
decoded rollout frame by frame.

The page reports what it shows as JSON in ``#pose-json`` (latent point, joint values) and
``#frame-json`` (playback frame, number of frames, joint values), read by the browser test
and by anyone checking a pose.

Dash serves its JavaScript (React, plotly.js) from the installed wheels
(``serve_locally=True``): the page needs no internet.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import threading
from typing import Any

import dash
import plotly.graph_objects as go
from dash import Input, Output, Patch, State, ctx, dcc, html
from werkzeug.serving import make_server

from motionlatent.viewer.session import ExplorerSession

__all__ = ["ExplorerServer", "build_app", "serve"]

log = logging.getLogger(__name__)

#: Distinct under grayscale too: the colours differ in lightness and the markers in shape.
_DEMO_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_DEMO_SYMBOLS = ("circle", "square", "diamond", "triangle-up", "cross", "x", "star")
#: Trace indices of the latent figure, patched by the callbacks.
_POINTER, _PATH = 0, 1
#: Trace indices of the 3-D figure.
_BODY, _TIP_PATH = 0, 1
_WRAP = {"whiteSpace": "pre-wrap", "wordBreak": "break-all", "margin": "2px"}


def _segments_xyz(points: list[list[float]], segments: list[tuple[int, int]],
                  axes: tuple[int, int, int]) -> dict[str, list[float | None]]:
    # One line trace for every segment, separated by None (Plotly breaks the line there);
    # ``axes`` picks the data axes shown as the view's x, y and vertical z.
    xs: list[float | None] = []
    ys: list[float | None] = []
    zs: list[float | None] = []
    for a, b in segments:
        for k in (a, b):
            xs.append(points[k][axes[0]])
            ys.append(points[k][axes[1]])
            zs.append(points[k][axes[2]])
        xs.append(None)
        ys.append(None)
        zs.append(None)
    return {"x": xs, "y": ys, "z": zs}


def _latent_figure(session: ExplorerSession) -> go.Figure:
    shading = session.confidence_map()
    (u0, u1), (v0, v1) = session.bounds()
    fig = go.Figure()
    # Only the heat map answers the pointer (the other traces skip hover), so the pose is
    # decoded at the cell under the mouse, not snapped to a nearby training latent.
    # The pointer and the synthesised path come first so their indices stay fixed.
    fig.add_trace(go.Scatter(x=[], y=[], mode="markers", name="pointer", hoverinfo="skip",
                             marker=dict(symbol="cross-thin", size=16, color="#d62728",
                                         line=dict(width=3, color="#d62728"))))
    fig.add_trace(go.Scatter(x=[], y=[], mode="lines", name="synthesised", hoverinfo="skip",
                             line=dict(color="#d62728", width=3, dash="dash")))
    # As in the static figures (motionlatent.plotting): white where the GPLVM is unsure,
    # grey where it is confident, on a square-root scale whose colorbar shows true values.
    ticks = [0.0, 0.05, 0.2, 0.5, 1.0]
    fig.add_trace(go.Heatmap(x=shading["u"], y=shading["v"],
                             z=[[max(c, 0.0) ** 0.5 for c in row]
                                for row in shading["confidence"]],
                             customdata=shading["confidence"],
                             colorscale=[[0.0, "#ffffff"], [1.0, "#949494"]], zmin=0.0,
                             zmax=1.0, name="confidence",
                             colorbar=dict(title=dict(text="GPLVM confidence", side="right"),
                                           thickness=12, tickvals=[t ** 0.5 for t in ticks],
                                           ticktext=[f"{t:g}" for t in ticks]),
                             hovertemplate="z = (%{x:.3f}, %{y:.3f})<br>"
                                           "confidence %{customdata:.2f}<extra></extra>"))
    if session.demonstrations:
        for m, (Z, name) in enumerate(zip(session.demonstrations,
                                          session.demonstration_names)):
            fig.add_trace(go.Scatter(
                x=Z[:, 0].tolist(), y=Z[:, 1].tolist(), mode="markers+lines", name=name,
                line=dict(width=1, color=_DEMO_COLOURS[m % len(_DEMO_COLOURS)]),
                marker=dict(size=4, symbol=_DEMO_SYMBOLS[m % len(_DEMO_SYMBOLS)],
                            color=_DEMO_COLOURS[m % len(_DEMO_COLOURS)]),
                hoverinfo="skip"))
    else:
        fig.add_trace(go.Scatter(x=session.Z[:, 0].tolist(), y=session.Z[:, 1].tolist(),
                                 mode="markers", name="training latents",
                                 marker=dict(size=4, color=_DEMO_COLOURS[0]),
                                 hoverinfo="skip"))
    fig.update_layout(
        xaxis=dict(title="latent z1", range=[u0, u1], constrain="domain"),
        yaxis=dict(title="latent z2", range=[v0, v1], scaleanchor="x", scaleratio=1),
        margin=dict(l=50, r=10, t=30, b=40), dragmode=False, hovermode="closest",
        legend=dict(orientation="h", y=-0.15), uirevision="latent",
        title=dict(text="latent space (point or click to pose)", font=dict(size=14)),
    )
    return fig


def _body_figure(session: ExplorerSession) -> go.Figure:
    pose = session.pose(session.Z[0])
    axes = session.body.display_axes
    fig = go.Figure()
    fig.add_trace(go.Scatter3d(**_segments_xyz(pose.points.tolist(), session.body.segments,
                                               axes),
                               mode="lines+markers", name=session.body.name,
                               line=dict(width=8, color="#444444"),
                               marker=dict(size=4, color="#1f77b4")))
    fig.add_trace(go.Scatter3d(x=[], y=[], z=[], mode="lines", name="synthesised tip path",
                               line=dict(width=4, color="#d62728", dash="dash")))
    everything = [pose.points[:, list(axes)]]
    for m, Z in enumerate(session.demonstrations):
        tip = session.pose_path(Z)[:, session.body.tip][:, list(axes)]
        everything.append(tip)
        fig.add_trace(go.Scatter3d(x=tip[:, 0].tolist(), y=tip[:, 1].tolist(),
                                   z=tip[:, 2].tolist(), mode="lines",
                                   name=f"{session.demonstration_names[m]} (tip)",
                                   line=dict(width=2,
                                             color=_DEMO_COLOURS[m % len(_DEMO_COLOURS)])))
    ranges = session.scene_box(everything)
    names = ["xyz"[a] + " (m)" for a in axes]
    fig.update_layout(
        scene=dict(xaxis=dict(title=names[0], range=ranges[0]),
                   yaxis=dict(title=names[1], range=ranges[1]),
                   zaxis=dict(title=names[2] + ", up", range=ranges[2]), aspectmode="cube"),
        margin=dict(l=0, r=0, t=30, b=0), uirevision="body",
        legend=dict(orientation="h", y=-0.05),
        title=dict(text=f"{session.body.name} at the decoded pose", font=dict(size=14)),
    )
    return fig


def _modulation_fields(session: ExplorerSession) -> list[Any]:
    first, second = ("amplitude A", "baseline z_m") if session.periodic else ("start z0",
                                                                               "goal g")
    fields: list[Any] = []
    for k, label in enumerate((first, second)):
        fields.append(html.Div([
            html.Label(f"{label}: ", style={"width": "8em", "display": "inline-block"}),
            dcc.Input(id=f"param-{k}-0", type="number", step="any", debounce=True,
                      style={"width": "7em"}),
            dcc.Input(id=f"param-{k}-1", type="number", step="any", debounce=True,
                      style={"width": "7em"}),
        ]))
    return fields


def build_app(session: ExplorerSession) -> dash.Dash:
    """The Dash app showing ``session`` (layout and callbacks; not yet serving)."""
    app = dash.Dash(__name__, serve_locally=True, title=f"motionlatent explorer: "
                    f"{session.body.name}", update_title=None)
    keys = list(session.default_parameters(0)) if session.demonstrations else []
    controls: list[Any]
    if session.demonstrations:
        controls = [
            html.Div([html.Label("demonstration: "), dcc.Dropdown(
                id="demo", clearable=False, value=0, style={"width": "14em"},
                options=[{"label": n, "value": m}
                         for m, n in enumerate(session.demonstration_names)])]),
            *_modulation_fields(session),
            html.Button("Synthesise and play", id="synthesise", n_clicks=0),
        ]
    else:
        controls = [html.P("This latent space has no demonstrations (a grid): point at the "
                           "plane to pose the body; there is nothing to synthesise.")]
    period_ms = max(40, int(round(1000 * session.dt)))
    app.layout = html.Div([
        html.H3(f"motionlatent explorer: {session.body.name}", style={"margin": "4px"}),
        html.Div([
            html.Div(dcc.Graph(id="latent", figure=_latent_figure(session),
                               config={"displaylogo": False}, style={"height": "560px"}),
                     style={"width": "48%", "display": "inline-block"}),
            html.Div(dcc.Graph(id="body3d", figure=_body_figure(session),
                               config={"displaylogo": False}, style={"height": "560px"}),
                     style={"width": "48%", "display": "inline-block"}),
        ]),
        html.Div(controls, id="controls", style={"margin": "6px"}),
        html.Div([html.Span("pose: "), html.Pre(id="pose-json", children="{}", style=_WRAP)]),
        html.Div([html.Span("playback: "), html.Pre(id="frame-json", children="{}", style=_WRAP)]),
        dcc.Store(id="synthesis"),
        dcc.Interval(id="player", interval=period_ms, n_intervals=0, disabled=True),
    ], style={"fontFamily": "sans-serif", "fontSize": "13px"})

    def show(points: list[list[float]]) -> Patch:
        body = Patch()
        xyz = _segments_xyz(points, session.body.segments, session.body.display_axes)
        for axis in "xyz":
            body["data"][_BODY][axis] = xyz[axis]
        return body

    @app.callback(
        Output("body3d", "figure"), Output("latent", "figure"), Output("pose-json", "children"),
        Input("latent", "hoverData"), Input("latent", "clickData"),
        prevent_initial_call=True,
    )
    def point(hover: dict | None, click: dict | None) -> tuple[Any, Any, str]:
        # A click also moves the mouse: when both arrive in one update, the click is where
        # the pointer came to rest (Plotly throttles hover events on the way).
        clicked = any(t["prop_id"] == "latent.clickData" for t in ctx.triggered)
        data = click if clicked else hover
        if not data or not data.get("points"):
            raise dash.exceptions.PreventUpdate
        z = [float(data["points"][0]["x"]), float(data["points"][0]["y"])]
        pose = session.pose(z)
        latent = Patch()
        latent["data"][_POINTER]["x"] = [z[0]]
        latent["data"][_POINTER]["y"] = [z[1]]
        readout = {"z": z, "joints": pose.joints.tolist(), "confidence": pose.confidence,
                   "joint_names": session.body.joint_names}
        return show(pose.points.tolist()), latent, json.dumps(readout)

    if not session.demonstrations:
        return app

    @app.callback(*[Output(f"param-{k}-{i}", "value") for k in range(2) for i in range(2)],
                  Input("demo", "value"))
    def defaults(demo: int) -> list[float]:
        values = session.default_parameters(int(demo))
        return [round(values[key][i], 4) for key in keys for i in range(2)]

    @app.callback(
        Output("synthesis", "data"), Output("player", "n_intervals"),
        Output("player", "disabled"),
        Output("latent", "figure", allow_duplicate=True),
        Output("body3d", "figure", allow_duplicate=True),
        Input("synthesise", "n_clicks"), State("demo", "value"),
        *[State(f"param-{k}-{i}", "value") for k in range(2) for i in range(2)],
        prevent_initial_call=True,
    )
    def synthesise(_clicks: int, demo: int, *values: float | None) -> tuple[Any, ...]:
        if any(v is None for v in values):
            raise dash.exceptions.PreventUpdate
        parameters = {key: [values[2 * k], values[2 * k + 1]] for k, key in enumerate(keys)}
        result = session.synthesise(int(demo), **parameters)
        latent = Patch()
        latent["data"][_PATH]["x"] = result.Z[:, 0].tolist()
        latent["data"][_PATH]["y"] = result.Z[:, 1].tolist()
        tip = result.points[:, session.body.tip][:, list(session.body.display_axes)]
        body = Patch()
        for i, axis in enumerate("xyz"):
            body["data"][_TIP_PATH][axis] = tip[:, i].tolist()
        stored = {"Z": result.Z.tolist(), "joints": result.joints.tolist(),
                  "points": result.points.tolist(), "demonstration": int(demo),
                  "parameters": {k: v.tolist() for k, v in result.parameters.items()}}
        return stored, 0, False, latent, body

    @app.callback(
        Output("body3d", "figure", allow_duplicate=True),
        Output("latent", "figure", allow_duplicate=True),
        Output("frame-json", "children"), Output("player", "disabled", allow_duplicate=True),
        Input("player", "n_intervals"), State("synthesis", "data"),
        prevent_initial_call=True,
    )
    def play(frame: int, stored: dict | None) -> tuple[Any, ...]:
        if not stored:
            raise dash.exceptions.PreventUpdate
        frames = len(stored["Z"])
        frame = min(int(frame), frames - 1)
        latent = Patch()
        latent["data"][_POINTER]["x"] = [stored["Z"][frame][0]]
        latent["data"][_POINTER]["y"] = [stored["Z"][frame][1]]
        readout = {"frame": frame, "frames": frames, "z": stored["Z"][frame],
                   "joints": stored["joints"][frame], "demonstration": stored["demonstration"],
                   "parameters": stored["parameters"]}
        return (show(stored["points"][frame]), latent, json.dumps(readout),
                frame >= frames - 1)

    return app


class ExplorerServer:
    """A running explorer (a WSGI server in a daemon thread).

    Attributes:
        url: the page's address, ``http://host:port/``.
    """

    def __init__(self, app: dash.Dash, host: str, port: int) -> None:
        self._server = make_server(host, port, app.server, threaded=True)
        self.url = f"http://{host}:{self._server.server_port}/"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True,
                                        name="motionlatent-explorer")

    def start(self) -> ExplorerServer:
        self._thread.start()
        log.info("explorer at %s", self.url)
        return self

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C), then stop."""
        try:
            while self._thread.is_alive():
                self._thread.join(0.5)
        except KeyboardInterrupt:
            log.info("explorer stopped")
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        """Stop serving and release the port."""
        self._server.shutdown()
        self._server.server_close()


def serve(session: ExplorerSession, host: str = "127.0.0.1", port: int = 8050
          ) -> ExplorerServer:
    """Serve the explorer of ``session`` in the background and return the running server.

    Args:
        session: what to show.
        host: the interface to bind; the loopback address by default. Any other address
            makes the page (which has no authentication) reachable from the network, so it
            must be asked for explicitly, and a warning is logged.
        port: TCP port; 0 picks a free one (see ``ExplorerServer.url``).
    """
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback:
        log.warning("explorer bound to %s: reachable from the network, without "
                    "authentication", host)
    return ExplorerServer(build_app(session), host, port).start()
