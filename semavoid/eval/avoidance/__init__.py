"""The avoidance rates: on-mask and kept fractions of a detector over a loader (:mod:`.rates`, used by the
training summary), and the ``avoidance`` benchmark (:mod:`.benchmark`) on the images of :mod:`.data`."""
