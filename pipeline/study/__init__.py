"""The wiring between params.yaml, models/ and the domain: typed settings and where the models live."""
