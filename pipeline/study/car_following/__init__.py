"""The human models on car-following pairs (the ``car_following`` stage's study), one module per concept.

* :mod:`.settings`: the stage's settings and the models' parameter names;
* :mod:`.calibration`: every model calibrated pooled on the train pairs and free-run on the test pairs, and
  the protocol check against the published calibrations;
* :mod:`.band`: the GP on top of the spacing model and the free-run band of the gap;
* :mod:`.drivers`: per-driver fits of the spacing response;
* :mod:`.plants`: the real drivers exported as Monte-Carlo plants.
"""
