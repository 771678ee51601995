"""MLflow: the store, runs, saved views, the GP as a pyfunc model and the UI."""
