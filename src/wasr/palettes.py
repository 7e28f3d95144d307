"""The colours of class masks, each as (obstacle, water, sky) RGB (WASR_SPEC.md section 1):
``lars`` (LaRS and the PyTorch WaSR), ``mods`` (the MODS evaluator's defaults) and ``modd2``
(the TensorFlow WaSR's output).  Plain data, so that the command line lists the choices
without loading NumPy."""

PALETTES = {
    "lars": ((247, 195, 37), (41, 167, 224), (90, 75, 164)),
    "mods": ((0, 0, 0), (255, 0, 0), (0, 255, 0)),
    "modd2": ((246, 193, 59), (51, 168, 222), (69, 78, 161)),
}
