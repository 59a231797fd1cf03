"""The foundations every layer stands on, importing nothing of the others.

* :mod:`.results`: :class:`LoomingEstimate`, :class:`ScaleEstimate`,
  :class:`SlantEstimate`, :class:`LoomingError`, JSON-safe values;
* :mod:`.validate`: one check per kind of argument;
* :mod:`.options`: method options to a frozen config;
* :mod:`.geometry`: pinhole camera, poses, planes, ground-truth range and looming;
* :mod:`.image`: frames to grey, windows;
* :mod:`.kinematics`: looming from log range ratios (the constant-speed step);
* :mod:`.keypoints`: the keypoint distance-ratio scale of two windows (the keypoint baseline's and the
  robust method's keypoint stream);
* :mod:`.methods`: the registry of methods; :mod:`.estimator`: the front end;
* :mod:`.io`: atomic output files.
"""
