import numpy as np
import pytest
from PIL import Image

from pikupiku_usd.errors import OutputError
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.results import ChannelResult
from pikupiku_usd.plot import DPI, PANEL_SIZE, choose_results, plot_results


def result(channel, amount, animation="/Faces/Happy/Anim"):
    t = np.arange(90) / 30
    blocked = np.clip(t / 2, 0, 1)
    detailed = blocked + amount * np.sin(7 * t)
    return ChannelResult(
        animation=animation, channel=channel, action_unit="AU12", options=SamplerOptions(window=15, alpha=0.9),
        strength=1.0, times=t, fps=30.0, blocked=blocked, detailed=detailed, reference_frames=1000,
    )


def test_most_changed_first_and_capped():
    results = [result("a", 0.01), result("b", 0.2), result("c", 0.05)]
    assert [r.channel for r in choose_results(results, max_panels=2)] == ["b", "c"]


def test_named_channels_in_given_order_and_unknown_refused():
    results = [result("a", 0.01), result("b", 0.2)]
    assert [r.channel for r in choose_results(results, channels=["a", "b"])] == ["a", "b"]
    with pytest.raises(OutputError, match="zz not among the detailed channels"):
        choose_results(results, channels=["zz"])


def test_png_has_one_panel_per_channel_and_expected_size(tmp_path):
    results = [result(c, 0.01 * i) for i, c in enumerate("abcde")]
    path = tmp_path / "plot.png"
    fig = plot_results(results, path, max_panels=4)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 4
    titles = [ax.get_title(loc="left") for ax in visible]
    assert titles[0] == f"Anim: e (AU12)   {SamplerOptions().mode}  N=15  α=0.9"
    for ax in visible:
        assert [line.get_label() for line in ax.get_lines()] == ["blocked", "detailed"]
    assert visible[0].get_ylim() == visible[-1].get_ylim()  # one value scale for all panels
    assert fig.legends, "the figure has a legend"
    with Image.open(path) as img:
        assert img.format == "PNG"
        # 3 columns x 2 rows of panels
        assert img.size == (round(3 * PANEL_SIZE[0] * DPI), round((2 * PANEL_SIZE[1] + 0.6) * DPI))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plot.png"]


def test_no_results_is_an_error(tmp_path):
    with pytest.raises(OutputError, match="no detailed channel"):
        plot_results([], tmp_path / "p.png")
    assert not (tmp_path / "p.png").exists()


def test_plotting_leaves_the_host_backend_alone(tmp_path):
    # Found in review: figure_for forced the process-wide backend to Agg, which would
    # switch a notebook's or a DCC's own backend under it.
    import matplotlib

    previous = matplotlib.get_backend()
    matplotlib.use("svg", force=True)
    try:
        plot_results([result("a", 0.1)], tmp_path / "p.png")
        assert matplotlib.get_backend().lower() == "svg"
    finally:
        matplotlib.use(previous, force=True)
    with Image.open(tmp_path / "p.png") as image:
        assert image.format == "PNG"


@pytest.mark.parametrize(
    "animation, shown",
    [
        ("/Faces/Happy/happy", "happy"),
        ("/animations/0(Key|Take 001|BaseLayer)/nodes/2", "Key|Take 001|BaseLayer"),
        ("/animations/1(sad)/nodes/1(Sad)", "Sad"),
        ("/animations/3/nodes/0", "0"),
    ],
)
def test_panel_title_names_the_animation_readably(tmp_path, animation, shown):
    fig = plot_results([result("jawOpen", 0.1, animation=animation)], tmp_path / "p.png")
    assert fig.axes[0].get_title(loc="left").startswith(f"{shown}: jawOpen (AU12)")
