"""Interactive figures for the lecture notebooks: controls that redraw a figure, with no Output widget.

A notebook writes the figure as a function of its parameters that *returns* the matplotlib figure
(or a string), and hands it to :func:`explore` with one control per parameter::

    def show(b=0.7, n_iter=40):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.semilogy(errors(b, n_iter))
        ax.set(xlabel="iteration", ylabel="pose error", title=f"b = {b:.2f}")
        return fig

    explore(show, b=widgets.FloatSlider(value=0.7, min=0.45, max=1.0, step=0.05, description="b"),
            n_iter=(10, 80, 10))

The cell's output is one display bundle: the controls with the figure as an ``ipywidgets.Image``
(what JupyterLab and a page with the widget manager show), and the first rendering as a plain
``image/png`` (what a page, a viewer or a test without widgets shows: the static figure). Moving a
control redraws the image in place.

Why not ``ipywidgets.interact``: it prints into an ``Output`` widget, and for an Output widget the
headless runners (nbclient, so ``jupyter nbconvert --execute``, nbmake, papermill) answer the kernel
on the shell socket while they wait for the cell's execute reply on that same socket; zmq's asyncio
poll then misses the reply until the whole cell timeout has passed (jupyter/nbclient#312). An
``Image`` and a few controls are plain widget models: nothing is sent back, nothing can stall.
"""

from __future__ import annotations

import base64
import html
import inspect
import io
import traceback
from typing import Any, Callable

import ipywidgets as widgets

__all__ = ["Explorer", "explore", "figure_png"]

#: DOM classes the browser tests (and a page's CSS) find the parts by.
BOX_CLASS, FIGURE_CLASS, TEXT_CLASS, STATUS_CLASS = "course-explorer", "course-figure", "course-text", "course-status"


def figure_png(fig) -> bytes:
    """The PNG of a matplotlib figure as the inline backend renders it (its own dpi, tight bounding box)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", facecolor="white")
    return buf.getvalue()


def _control(name: str, abbrev: Any, default: Any, continuous_update: bool) -> widgets.ValueWidget:
    """A control from a widget or one of ``interact``'s abbreviations: ``(min, max[, step])`` a slider,
    a list or dict a dropdown, a bool a checkbox, a str a text box."""
    control = widgets.interactive.widget_from_abbrev(abbrev, default)
    if not isinstance(control, widgets.ValueWidget) or isinstance(control, widgets.fixed):
        raise TypeError(f"explore: cannot make a control for {name!r} from {abbrev!r}; expected a widget "
                        "(e.g. widgets.FloatSlider(...)), a (min, max[, step]) tuple, a list of options, a bool or a str")
    if not control.description:
        control.description = name
    if "continuous_update" in control.keys:
        control.continuous_update = continuous_update
    return control


class Explorer(widgets.VBox):
    """Controls above a figure (or text) that ``draw(**values)`` redraws whenever a control changes.

    ``draw`` returns a matplotlib ``Figure`` (shown as an ``ipywidgets.Image``; it is closed once
    rendered, so the inline backend does not show it a second time) or a ``str`` (shown as
    preformatted text); ``rendering`` holds the last one (PNG bytes or the str). An exception while redrawing is shown under the figure, which keeps its last
    good rendering; an exception at the first rendering propagates (it is the cell's error).
    """

    def __init__(self, draw: Callable[..., Any], /, *, continuous_update: bool = False, **controls: Any):
        try:
            parameters = inspect.signature(draw).parameters
        except (TypeError, ValueError):
            parameters = {}
        takes_any = any(p.kind is p.VAR_KEYWORD for p in parameters.values())
        unknown = [n for n in controls if n not in parameters and not takes_any]
        if parameters and unknown:
            raise TypeError(f"explore: {getattr(draw, '__name__', draw)!r} has no parameter {unknown[0]!r} "
                            f"(its parameters: {', '.join(parameters) or 'none'})")
        if not controls:
            raise TypeError("explore: give at least one control, e.g. explore(draw, b=widgets.FloatSlider(...))")
        empty = inspect.Parameter.empty
        self.draw = draw
        self.controls = {n: _control(n, a, parameters[n].default if n in parameters else empty, continuous_update)
                         for n, a in controls.items()}
        # One label width for all controls, wide enough for the longest (the default 80 px cuts labels off).
        width = f"{max(len(c.description) for c in self.controls.values()) + 2}ch"
        for c in self.controls.values():
            if "style" in c.keys and hasattr(c.style, "description_width"):
                c.style.description_width = width
        self.rendering = first = self._render()
        if isinstance(first, bytes):
            self.view = widgets.Image(value=first, format="png", layout=widgets.Layout(max_width="100%", height="auto"),
                                      _dom_classes=(FIGURE_CLASS,))
        else:
            self.view = widgets.HTML(_pre(first), _dom_classes=(TEXT_CLASS,))
        self.status = widgets.HTML("", _dom_classes=(STATUS_CLASS,))
        for c in self.controls.values():
            c.observe(self._redraw, names="value")
        super().__init__([*self.controls.values(), self.view, self.status], _dom_classes=(BOX_CLASS,))

    def values(self) -> dict[str, Any]:
        """The controls' current values, by parameter name (what ``draw`` is called with)."""
        return {n: c.get_interact_value() for n, c in self.controls.items()}

    def _render(self) -> bytes | str:
        import matplotlib.pyplot as plt
        from matplotlib.figure import Figure

        before = set(plt.get_fignums())
        try:
            result = self.draw(**self.values())
            if isinstance(result, Figure):
                return figure_png(result)
            if isinstance(result, str):
                return result
            raise TypeError(f"explore: {getattr(self.draw, '__name__', 'draw')} must return a matplotlib Figure or a str, "
                            f"got {type(result).__name__} (end it with `return fig`, not plt.show())")
        finally:
            for number in set(plt.get_fignums()) - before:  # the figure(s) it drew: rendered, not shown again
                plt.close(number)

    def _redraw(self, change=None) -> None:
        self.status.value = "<i>redrawing…</i>"
        try:
            result = self._render()
            if isinstance(result, bytes) != isinstance(self.view, widgets.Image):
                raise TypeError("explore: draw returned a figure once and a str another time; return one kind")
        except Exception as exc:  # noqa: BLE001 - shown to the student, who can move the control back
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self.status.value = (f'<pre style="color: #b00">{html.escape(type(exc).__name__)}: {html.escape(str(exc))}\n'
                                 f"  (line {where.lineno} of {html.escape(where.name)}) — the figure above is the last good one</pre>")
            return
        self.rendering = result
        self.view.value = result if isinstance(result, bytes) else _pre(result)
        self.status.value = ""

    def _repr_mimebundle_(self, **kwargs):
        """The widget view plus the current rendering as a static ``image/png`` (or ``text/plain``)."""
        data = super()._repr_mimebundle_(**kwargs)
        if isinstance(self.rendering, bytes):
            data["image/png"] = base64.b64encode(self.rendering).decode("ascii")
        else:
            data["text/plain"] = self.rendering
        return data


def _pre(text: str) -> str:
    return f"<pre>{html.escape(text)}</pre>"


def explore(draw: Callable[..., Any], /, *, continuous_update: bool = False, **controls: Any) -> Explorer:
    """Controls for ``draw``'s parameters above the figure it returns, redrawn when a control changes.

    ``controls`` maps parameter names to widgets or ``interact`` abbreviations; parameters without a
    control keep their defaults. Sliders update when released (``continuous_update=False``): one
    redraw per move, not one per pixel dragged. Make the result the cell's last expression (no
    semicolon) or ``display`` it. See the module docstring for an example.
    """
    return Explorer(draw, continuous_update=continuous_update, **controls)
