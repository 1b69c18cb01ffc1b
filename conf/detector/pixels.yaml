# The embedded pixel detector: background model, connected components, shape/colour classifier.
name: pixels
min_area_px: 12
min_confidence: 0.3
