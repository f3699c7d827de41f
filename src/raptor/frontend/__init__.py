"""Image front-end: visual trackers (:mod:`raptor.frontend.track`) and detectors."""
