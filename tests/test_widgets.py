"""course.widgets.explore: controls that redraw a figure without an Output widget."""

from __future__ import annotations

import base64

import ipywidgets as widgets
import matplotlib

matplotlib.use("agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from course.widgets import Explorer, explore, figure_png  # noqa: E402


def line(slope=1.0, label="a"):
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, slope]); ax.set_title(label)
    return fig


def descendants(w):
    yield w
    for child in getattr(w, "children", ()):
        yield from descendants(child)


def test_first_rendering_is_the_figure_of_the_defaults_and_a_static_png():
    e = explore(line, slope=widgets.FloatSlider(value=2.0, min=0, max=3), label=["a", "b"])
    assert e.values() == {"slope": 2.0, "label": "a"}
    assert e.view.value == e.rendering == figure_png(line(2.0, "a"))  # same pixels as drawing it directly
    bundle = e._repr_mimebundle_()
    assert base64.b64decode(bundle["image/png"]) == e.rendering
    assert bundle["application/vnd.jupyter.widget-view+json"]["model_id"] == e.model_id


def test_no_output_widget_anywhere():
    """The root of the nbclient stall (jupyter/nbclient#312): an Output widget. There is none."""
    e = explore(line, slope=(0.0, 3.0))
    assert not any(isinstance(w, widgets.Output) for w in descendants(e))


def test_a_control_change_redraws_the_figure_with_the_new_value():
    e = explore(line, slope=(0.0, 3.0, 0.5), label=["a", "b"])
    before = e.view.value
    e.controls["label"].value = "b"
    assert e.view.value != before and e.view.value == figure_png(line(e.values()["slope"], "b"))
    assert e.status.value == ""


def test_figures_are_closed_once_rendered():
    plt.close("all")
    line()  # drawn directly: stays open, as in any notebook
    e = explore(line, slope=(0.0, 3.0))
    e.controls["slope"].value = 0.5
    assert plt.get_fignums() == [1]  # explore's own figures closed: the inline backend won't show them twice


def test_an_error_while_redrawing_is_shown_and_the_last_figure_kept():
    def fragile(x=1.0):
        if x < 0.5:
            raise ValueError("x must be at least 0.5")
        return line(x)

    e = explore(fragile, x=(0.0, 2.0))
    good = e.view.value
    e.controls["x"].value = 0.1
    assert "ValueError: x must be at least 0.5" in e.status.value and "fragile" in e.status.value
    assert e.view.value == good
    e.controls["x"].value = 1.5
    assert e.status.value == "" and e.view.value != good


def test_text_output():
    e = explore(lambda n=2: "<" * n, n=(1, 5))
    assert e.view.value == "<pre>&lt;&lt;</pre>"  # the default n = 2
    e.controls["n"].value = 4
    assert e.view.value == "<pre>&lt;&lt;&lt;&lt;</pre>" and e._repr_mimebundle_()["text/plain"] == "<<<<"


def test_labels_are_not_cut_and_sliders_update_on_release():
    e = explore(line, slope=widgets.FloatSlider(description="a long description"), label=["a"])
    widths = {c.style.description_width for c in e.controls.values()}
    assert widths == {f"{len('a long description') + 2}ch"}
    assert e.controls["slope"].continuous_update is False


@pytest.mark.parametrize("call, message", [
    (lambda: explore(line, slop=(0, 1)), "has no parameter 'slop'"),
    (lambda: explore(line), "at least one control"),
    (lambda: explore(line, slope=object()), "cannot make a control for 'slope'"),
    (lambda: explore(lambda x=1: None, x=(0, 2)), "must return a matplotlib Figure or a str, got NoneType"),
])
def test_bad_use_says_what_was_wrong(call, message):
    with pytest.raises(TypeError, match=message):
        call()


def test_explorer_is_a_widget_box():
    assert isinstance(explore(line, slope=(0.0, 1.0)), (Explorer, widgets.VBox))
