"""``app.py --record OUT.rrd --headless``: plan once, stream it into a Rerun recording, exit.

The same sinks as the app, without a server: each diffusion step becomes a
:class:`~gpd_viz.viz.history.StepFrame` for the recorder, then the last steps'
samples are stitched and the stitching and the chosen path are logged too.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..costs import PRESETS
from ..diffusion.schedule import respaced
from ..planners import (PLANNERS, Context, Options, ProblemError, diffusion_steps, load_model,
                        stitch_candidates, stitch_stream)
from ..scene import SceneError, load_scene
from .history import frame_from_step
from .recorder import Recorder
from .stitch_trace import StitchTrace

EXIT_FAILED = 1  # planned and recorded, but stitching found no valid path
EXIT_USAGE = 2


def record(scene_path: Path, out: Path, planner: str = "gpd", options: Options = Options()) -> int:
    """Plan ``scene_path`` with ``planner``, write ``out``; the exit status."""
    try:
        scene = load_scene(scene_path)
        model = load_model(PLANNERS[planner].space, options)
        if options.steps is not None:
            respaced(model.schedule, options.steps)  # says so now if --steps exceeds the model's T
        context = Context.build(scene, device=options.device)
    except (SceneError, ProblemError, OSError, ValueError) as e:
        print(f"gpd_viz: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    guides = PRESETS[PLANNERS[planner].preset]
    t0 = time.perf_counter()
    try:
        recorder = Recorder(out, context, guides)
        steps = []
        for step in diffusion_steps(PLANNERS[planner], context, options, guides):
            frame = frame_from_step(context, step)
            recorder.log_step(frame)
            steps.append(step)
        candidates, final = stitch_candidates(steps)
        trace = StitchTrace(context, candidates.double().cpu().numpy())
        records = stitch_stream(context, candidates, options, final)
        while True:
            try:
                trace.add(next(records))
            except StopIteration as done:
                trace.finish(done.value)
                break
        recorder.log_stitching(trace)
        recorder.log_plan(trace.final if trace.final is not None else frame.best_q)
        recorder.close()
    except OSError as e:
        print(f"gpd_viz: error: {out}: {e}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        context.close()
    verdict = "stitched" if trace.result.success else f"stitching failed: {trace.result.failure}"
    print(f"gpd_viz: {planner} on {scene.name}: {len(steps)} steps, {verdict}, {time.perf_counter() - t0:.1f} s; "
          f"wrote {out}", flush=True)
    return 0 if trace.result.success else EXIT_FAILED
