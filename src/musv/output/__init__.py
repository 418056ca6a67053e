"""What a run leaves behind: figures, the animation, ``report.html`` and the run folder.

* :mod:`musv.output.plots`: the paper's figures (paths, USV 1's speed, separation);
* :mod:`musv.output.figures`: every figure of a run folder, as PNG and SVG;
* :mod:`musv.output.animation`: the fleet sailing, as a GIF (and an MP4 with ffmpeg);
* :mod:`musv.output.report`: ``report.html``, one self-contained page;
* :mod:`musv.output.run_folder`: the one writer of a run folder (log, metrics,
  figures, animation, report) that ``musv run``, ``musv live``,
  ``musv reproduce`` and ``musv sweep --replay`` share.

Nothing is imported here, so ``import musv.output.run_folder`` does not pull
in matplotlib until a figure is drawn.
"""
