"""The run panel: planner options, the buttons, the step and waypoint sliders, the readout.

Only widgets live here; :class:`~gpd_viz.viz.run_panel.RunPanel` wires them to the planner. Guide
check boxes depend on the planner's preset (run folder) and on the run being shown
(arrow folder), so both sets are rebuilt when those change.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.uplot as uplot

from ..bernstein import HORIZON
from ..costs import PRESETS, Guide
from ..planners import PLANNERS, SAMPLER_FLAGS
from . import APP_PLANNERS
from .compare import KEPT_RUNS, NONE
from .focus import ALL, FOCUS_CHOICES
from .run_view import FOCUS_COLOR, GUIDE_COLOR_NAMES, LEGEND, guide_color

MAX_LATE_UPDATES = 8  # the app's bounds on the sampler's levers: a browser can ask for no more work
MAX_REFINE_STEPS = 256


def bounded(number: viser.GuiNumberHandle) -> int:
    """A number control's value as an int within its bounds: a browser may send any value."""
    value = float(number.value)
    if value != value:  # NaN
        return int(number.min)
    return int(round(min(max(value, number.min), number.max)))


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#" + "".join(f"{v:02x}" for v in rgb)


class Controls:
    def __init__(
        self,
        server: viser.ViserServer,
        *,
        steps: int,
        planner: str,
        samples: int,
        seed: int,
        initial_steps: int,
        late_updates: int,
        refine_steps: int,
        recordings_dir: str = "recordings",
    ):
        """The panel's folders; ``steps`` is the model's T, ``initial_steps`` the T a run starts with."""
        self._gui = server.gui
        with self._gui.add_folder("Run"):
            self._add_run(steps, planner, samples, seed, initial_steps, late_updates, refine_steps, recordings_dir)
        with self._gui.add_folder("Diffusion step"):
            self._add_step(steps)
        with self._gui.add_folder("Focus"):
            self._add_focus(samples)
        with self._gui.add_folder("Compare"):
            self.compare = self._gui.add_dropdown(
                "Compare with",
                (NONE,),
                initial_value=NONE,
                hint=f"one of the last finished runs on this scene (up to {KEPT_RUNS}), drawn in teal at the same step",
            )
            self.compare_text = self._gui.add_markdown("Finish two runs to compare them.")
        with self._gui.add_folder("Stitching"):
            self.event = self._gui.add_slider("Stitch event", 0, 1, 1, 0, disabled=True)
            self.event_text = self._gui.add_markdown("Press **Stitch** after a run.")
        self.set_guides(PRESETS[PLANNERS[planner].preset])

    def _add_run(
        self,
        steps: int,
        planner: str,
        samples: int,
        seed: int,
        initial_steps: int,
        late_updates: int,
        refine_steps: int,
        recordings_dir: str,
    ) -> None:
        gui = self._gui
        self.planner = gui.add_dropdown("Planner", APP_PLANNERS, initial_value=planner)
        self.samples = gui.add_number("Samples per guide", samples, min=1, max=256, step=1)
        self.scale = gui.add_slider("Guidance scale", 0.0, 3.0, 0.05, 1.0)
        self.steps = gui.add_number(
            "T (diffusion steps)",
            min(initial_steps, steps),
            min=1,
            max=steps,
            step=1,
            hint="the model's training T, or fewer: the schedule is respaced",
        )
        self.seed = gui.add_number("Seed", seed, step=1)
        self._add_levers(late_updates, refine_steps)
        self._guide_folder = gui.add_folder("Guides")
        self.guide_boxes: list[viser.GuiCheckboxHandle] = []
        self.run = gui.add_button("Run", icon=viser.Icon.PLAYER_PLAY, hint="stream every diffusion step")
        self.step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="one denoising step")
        self.stitch = gui.add_button("Stitch", icon=viser.Icon.ROUTE, hint="stitch the last steps' samples")
        self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY_FILLED, hint="animate the chosen trajectory")
        self.record_path = gui.add_text(
            "Recording file", "run.rrd", hint=f"a file name: Save writes it in {recordings_dir}/ on the server"
        )
        self.overwrite = gui.add_checkbox("Overwrite", False, hint="Save replaces a recording of that name")
        self.save = gui.add_button("Save recording", icon=viser.Icon.DEVICE_FLOPPY)
        self.download = gui.add_button(
            "Download recording", icon=viser.Icon.DOWNLOAD, hint="the recording, to this browser's downloads"
        )
        self.message = gui.add_markdown("")

    def _add_levers(self, late_updates: int, refine_steps: int) -> None:
        hints = {name: text for _, name, _, text in SAMPLER_FLAGS}
        self.late_updates = self._gui.add_number(
            "Late updates", late_updates, min=1, max=MAX_LATE_UPDATES, step=1, hint=hints["late_updates"]
        )
        self.refine_steps = self._gui.add_number(
            "Refine steps", refine_steps, min=0, max=MAX_REFINE_STEPS, step=1, hint=hints["refine_steps"]
        )

    def _add_step(self, steps: int) -> None:
        gui = self._gui
        self.step_slider = gui.add_slider("Step t", 0, steps, 1, steps)
        self.waypoint = gui.add_slider("Waypoint", 0, HORIZON - 1, 1, HORIZON // 2)
        self.samples_on = gui.add_checkbox("Show samples", True)
        self.arrow_scale = gui.add_slider(
            "Arrow scale", 0.5, 20.0, 0.5, 5.0, hint="gradient arrows: the update's displacement times this"
        )
        self.every = gui.add_checkbox(
            "Every sample",
            False,
            hint="off: arrows for each guide's best and worst sample; above 64 samples, the lowest-cost paths",
        )
        self._arrow_folder = gui.add_folder("Gradient arrows")
        self.arrow_boxes: list[viser.GuiCheckboxHandle] = []
        self.readout = gui.add_markdown("No run yet: press **Run** or **Step**.")
        gui.add_markdown(LEGEND)
        self._plot: viser.GuiUplotHandle | None = None
        self._plot_order = self.readout.order + 1

    def _add_focus(self, samples: int) -> None:
        gui = self._gui
        self.focus = gui.add_dropdown(
            "Focus",
            FOCUS_CHOICES,
            initial_value=ALL,
            hint="one sample's layers only; the choice holds over the steps",
        )
        self.focus_sample = gui.add_number(
            "Sample #", 0, min=0, max=samples - 1, step=1, hint="guide g's sample n is g * N + n"
        )
        self.focus_text = gui.add_markdown("")
        self.focus_plot = gui.add_uplot(
            (np.zeros(0), np.zeros(0), np.zeros(0)),
            (
                uplot.Series(label="step t"),
                uplot.Series(label="this sample", stroke=_hex(FOCUS_COLOR), width=2),
                uplot.Series(label="its guide's min", stroke="#888888", width=1),
            ),
            title="log10(1 + cost) of the focused sample",
            aspect=1.6,
            scales={"x": uplot.Scale(time=False, auto=True)},
            visible=False,
        )

    def guides(self) -> tuple[Guide, ...]:
        """The preset's guides whose box is ticked."""
        return tuple(guide for guide, box in zip(self._preset, self.guide_boxes) if box.value)

    def set_guides(self, preset: tuple[Guide, ...]) -> None:
        self._preset = preset
        for box in self.guide_boxes:
            box.remove()
        with self._guide_folder:
            self.guide_boxes = [self._gui.add_checkbox(guide.name, True) for guide in preset]

    def set_run_guides(self, guides: tuple[Guide, ...], on_toggle) -> None:
        """Arrow toggles and the cost plot for the guides of a new run."""
        for box in self.arrow_boxes:
            box.remove()
        with self._arrow_folder:
            self.arrow_boxes = [
                self._gui.add_checkbox(f"{guide.name} ({GUIDE_COLOR_NAMES[i % len(GUIDE_COLOR_NAMES)]})", True)
                for i, guide in enumerate(guides)
            ]
        for box in self.arrow_boxes:
            box.on_update(lambda _: on_toggle())
        if self._plot is not None:
            self._plot.remove()
        series = (
            uplot.Series(label="step t"),
            *(uplot.Series(label=g.name, stroke=_hex(guide_color(i)), width=2) for i, g in enumerate(guides)),
        )
        empty = tuple(np.zeros(0) for _ in series)
        self._plot = self._gui.add_uplot(
            empty,
            series,
            title="log10(1 + min cost) per guide",
            aspect=1.6,
            scales={"x": uplot.Scale(time=False, auto=True)},
            order=self._plot_order,
        )

    def arrows_on(self) -> list[bool]:
        return [box.value for box in self.arrow_boxes]

    def plot_costs(self, steps: np.ndarray, costs: np.ndarray) -> None:
        if self._plot is not None:
            self._plot.data = (steps, *np.log10(1 + np.maximum(costs, 0)))

    def plot_focus(self, series: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        """Steps, the focused sample's cost and its guide's min cost per step; None: no sample focused."""
        self.focus_plot.visible = series is not None
        if series is not None:
            steps, sample, guide_min = series
            self.focus_plot.data = (steps, *np.log10(1 + np.maximum(np.stack([sample, guide_min]), 0)))

    def set_compare_choices(self, labels: tuple[str, ...]) -> None:
        """The runs *Compare with* offers; the choice stays if its run is still offered."""
        keep = self.compare.value if self.compare.value in labels else NONE
        self.compare.options = labels
        self.compare.value = keep

    def set_events(self, count: int) -> None:
        self.event.max = max(count - 1, 1)
        self.event.disabled = count == 0
