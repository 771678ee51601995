"""A trained GP variant as an MLflow pyfunc model (logged as a model from code).

MLflow copies this file into the run's model and runs it when the model is
loaded; the model's artifacts are the variant's ``portable.npz`` and
``portable.json``, so loading needs numpy, scipy, pandas and this package, not
torch::

    import mlflow, pandas as pd
    gp = mlflow.pyfunc.load_model("runs:/<run id>/model")
    gp.predict(pd.DataFrame({"vh_prev": [20.0], "vl_prev": [21.0]}))
    # -> DataFrame with ``mean`` and ``variance`` (latent, as PortableGP.predict)

The inputs are the discrepancy state ``a_{k-1} = (v_H(k-1), v_leader(k-1))`` of
eq. (10) in m/s; ``mean`` is the predicted discrepancy ``d`` (m/s) and
``variance`` its latent variance (eq. 7b; add the logged ``hp.noise`` for a new
measurement).
"""

import warnings

import mlflow
import numpy as np
import pandas as pd

with warnings.catch_warnings():   # importing mlflow.pyfunc warns about MLflow's own type hints
    warnings.filterwarnings("ignore", message=".*Any type hint is inferred as AnyType")
    from mlflow.pyfunc import PythonModel

INPUTS = ("vh_prev", "vl_prev")
OUTPUTS = ("mean", "variance")

# The signature is explicit (inputs and outputs are logged with the model), so MLflow's advice to add type hints is moot.
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*Add type hints to the `predict` method")

    class PortableGPModel(PythonModel):
        """pyfunc wrapper of :class:`pipeline.gp.portable.PortableGP` (inputs and outputs: the logged signature)."""

        def load_context(self, context):
            from pathlib import Path

            from pipeline.gp.portable import PortableGP

            npz = Path(context.artifacts["portable_npz"])
            json_path = Path(context.artifacts["portable_json"])
            if npz.parent != json_path.parent or npz.name != "portable.npz" or json_path.name != "portable.json":
                raise ValueError(f"expected portable.npz and portable.json side by side, got {npz} and {json_path}")
            self.gp = PortableGP.load(npz.parent)

        def predict(self, context, model_input, params=None):
            frame = pd.DataFrame(model_input)
            a = frame[list(INPUTS)].to_numpy(dtype=float)
            mean, var = self.gp.predict(a)
            return pd.DataFrame({"mean": np.asarray(mean, dtype=float), "variance": np.asarray(var, dtype=float)})


mlflow.models.set_model(PortableGPModel())
