"""Post-processing: measures against references, figures and animations of a result."""
