"""Commands that are not DVC stages: add-dataset, fetch-paper-data / fetch-reference, validate, make-default-data."""
