"""``app.py --record OUT.rrd --headless``: plan once, stream it into a Rerun recording, exit.

With ``--rerun-connect`` / ``--rerun-serve`` the same recording also streams to a viewer
(:mod:`gpd_viz.viz.live`), with or without the file.

The same sinks as the app, without a server: each diffusion step becomes a
:class:`~gpd_viz.viz.history.StepFrame` for the recorder, then the last steps'
samples are stitched and the stitching and the chosen path are logged too.

It ends by judging the run as ``bench`` does: the best final sample (bench's ``gpd``, ``pd``...)
and the stitched path (``gpds``, ``pds``), so that a bench failure's replay command shows the
same verdict.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..costs import PRESETS
from ..diffusion.schedule import respaced
from ..evaluation import judge
from ..exit_codes import EXIT_OK, EXIT_PROBLEM, EXIT_USAGE
from ..importers import open_problem
from ..planners import (
    PLANNERS,
    Context,
    Options,
    ProblemError,
    best_final_sample,
    diffusion_steps,
    load_model,
    stitch_candidates,
    stitch_stream,
)
from ..scene import SceneError
from ..stitching import run_to_end
from ..writable import check_writable
from . import APP_PLANNER_OF
from .history import frame_from_step
from .live import Live
from .recorder import Recorder, run_name
from .stitch_trace import StitchTrace

EXIT_FAILED = EXIT_PROBLEM  # planned and recorded, but stitching found no valid path
STITCHING_PLANNER = {app: bench for bench, app in APP_PLANNER_OF.items()}  # gpd -> gpds: bench's name for Stitch


def record(
    scene_path: Path,
    out: Path | None,
    planner: str = "gpd",
    options: Options = Options(),
    problem: str | None = None,
    live: Live | None = None,
) -> int:
    """Plan ``scene_path`` (``problem`` of it, for a set: :func:`~gpd_viz.importers.open_problem`) with
    ``planner``, write ``out`` and/or stream to ``live``; the exit status."""
    guides = PRESETS[PLANNERS[planner].preset]
    try:
        if out is not None:
            check_writable(out, "--record", example="run.rrd")  # before the minutes of loading and planning
        scene = open_problem(scene_path, problem).problem.scene
        model = load_model(PLANNERS[planner].space, options, scene.robot)
        if options.steps is not None:
            respaced(model.schedule, options.steps)  # says so now if --steps exceeds the model's T
    except (SceneError, ProblemError, OSError, ValueError) as e:
        print(f"gpd_viz: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
        context = Context.build(scene, device=options.device, seed=options.seed)  # the seed bench gives its IK
    except ValueError as e:  # the scene's start or goal: named with its file, as check names it
        print(f"gpd_viz: error: {scene.source or scene_path}: {e}", file=sys.stderr)
        return EXIT_USAGE
    try:
        stream = diffusion_steps(PLANNERS[planner], context, options, guides)  # checks the prior against the robot
    except ValueError as e:
        context.close()
        print(f"gpd_viz: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    t0 = time.perf_counter()
    try:
        # Opened first: a file that cannot be written after all fails before planning.
        with Recorder(out, context, guides, live=live, name=run_name(scene, planner, options.seed)) as recorder:
            steps, frames = [], []
            for step in stream:
                frame = frame_from_step(context, step)
                recorder.log_step(frame)
                steps.append(step)
                frames.append(frame)
            recorder.log_samples(frames)
            candidates, final = stitch_candidates(steps)
            trace = StitchTrace(context, candidates.double().cpu().numpy())
            trace.finish(run_to_end(stitch_stream(context, candidates, options, final), each=trace.add))
            recorder.log_outcome(frame, trace)
        result = trace.result
        final_failure = judge(context, best_final_sample(context, steps[-1]))
        stitched_failure = result.failure or judge(context, result.final if result.success else None)
    except OSError as e:
        print(f"gpd_viz: error: {out}: {e}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        context.close()
    outcome = "stitched" if result.success else f"stitching failed: {result.failure}"
    sent = ([f"wrote {out}"] if out is not None else []) + ([f"streamed to {live.url}"] if recorder.streaming else [])
    print(
        f"gpd_viz: {planner} on {scene.name}, seed {options.seed}: {len(steps)} steps, {outcome}, "
        f"{time.perf_counter() - t0:.1f} s" + "".join(f"; {what}" for what in sent),
        flush=True,
    )
    stitching = STITCHING_PLANNER.get(planner, f"{planner} + stitching")
    for name, failure in ((planner, final_failure), (stitching, stitched_failure)):  # bench's verdicts on this run
        print(f"gpd_viz: as bench judges {name}: {failure or 'success'}", flush=True)
    return EXIT_OK if result.success else EXIT_FAILED
