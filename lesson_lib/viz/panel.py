"""The classroom demo's control panel (lesson 08): sliders for the throw, a noise seed and a
Throw button.  ipywidgets is needed only here (the ``course`` extra installs it)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lesson_lib.core.scenarios import WRITE_UP_THROWS

#: Slider ranges: the write-up's throw distribution (spawn point in m, velocity in m/s).
THROW_RANGES = WRITE_UP_THROWS.ranges()

ThrowHandler = Callable[[np.ndarray, np.ndarray, int], None]


def throw_panel(on_throw: ThrowHandler, initial: tuple[Sequence[float], Sequence[float]]):
    """A widget that calls ``on_throw(p0, v0, seed)`` when Throw is pressed, with what the
    sliders say; whatever ``on_throw`` prints or displays appears below the controls."""
    import ipywidgets as widgets

    names = list(THROW_RANGES)
    start = dict(zip(names, [*initial[0], *initial[1]], strict=False))
    sliders = {
        name: widgets.FloatSlider(
            value=float(start[name]),
            min=lo,
            max=hi,
            step=0.1,
            description=f"{name} ({'m' if name.endswith('0') else 'm/s'})",
            continuous_update=False,
        )
        for name, (lo, hi) in THROW_RANGES.items()
    }
    seed = widgets.IntText(value=0, description="noise seed")
    button = widgets.Button(description="Throw", button_style="success")
    output = widgets.Output()

    def pressed(_: object) -> None:
        p0 = np.array([sliders[n].value for n in ("x0", "y0", "z0")])
        v0 = np.array([sliders[n].value for n in ("vx", "vy", "vz")])
        with output:
            output.clear_output(wait=True)
            on_throw(p0, v0, int(seed.value))

    button.on_click(pressed)
    columns = widgets.HBox(
        [widgets.VBox([sliders[n] for n in ("x0", "y0", "z0")]), widgets.VBox([sliders[n] for n in ("vx", "vy", "vz")])]
    )
    return widgets.VBox([columns, widgets.HBox([seed, button]), output])
