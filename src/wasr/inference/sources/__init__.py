"""Where ``wasr predict`` takes its frames from, each a :class:`~wasr.inference.loop.FrameSource`.

A source is a class registered with :func:`register_source`: ``claims(spec)`` says whether it
reads a :class:`~wasr.inference.spec.PredictSpec`'s source, and constructing it with the spec and
the model's card opens it, checking everything a run needs (refused before any model is built).
The first class in :data:`SOURCES` that claims a spec opens it.  Every source also gives:

- ``origin``: the source as the run's settings name it, and ``settings``: what else of it changes the outputs;
- ``outputs``: the names of the sinks its runs write (:mod:`wasr.inference.sinks`);
- ``name``, ``fps``, ``palette``: its output name, frame rate, and a palette it imposes (or None).

Shipped, in the order they are asked: ``mods`` (a MODS folder, ``layout="mods"``), ``bag`` (ROS 2
bags), ``capture`` (videos, cameras, streams), ``images`` (an image, a folder, a glob).
"""

from .base import SOURCES, open_source, register_source  # noqa: F401

from . import mods, bag, capture, images  # noqa: F401 -- the shipped sources, in the order they are asked
