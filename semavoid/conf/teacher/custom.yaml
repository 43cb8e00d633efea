# Your own detector class (a semavoid.Detector subclass in an importable module):
# semavoid teacher=custom teacher._target_=my_pkg.MyDetector [+teacher.width=32 ...] [teacher.weights=FILE]
_target_: ???
weights: null
