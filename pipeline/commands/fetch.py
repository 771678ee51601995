"""Commands ``fetch-paper-data`` and ``fetch-reference``: files the paper's authors published, placed in data_raw/.

Both are published by the paper's authors (MIT licence) and are not
redistributed here.  They are downloaded from their public repository, or
copied from ``--from PATH``, and checked against their sha256:

* ``fetch-paper-data``: ``G1.mat``, the driving-simulator logs, to ``data_raw/G1.mat``;
  ``data.dataset`` in params.yaml is switched to ``g1``;
* ``fetch-reference``: the published nominal closed-loop run of the braking scenario
  (their ``ARX_simulation/20-10.mat``), to ``data_raw/reference/published_nominal_braking.mat``,
  which the ``replay`` stage compares the controllers with.
"""

import re
import shutil
import urllib.error
import urllib.request
from pathlib import Path

from pipeline.common import config
from pipeline.common.atomic import atomic_path, file_digest
from pipeline.common.errors import PipelineError
from pipeline.paper import G1 as TARGET
from pipeline.paper import G1_SHA256 as SHA256
from pipeline.paper import G1_URL as URL
from pipeline.paper import PAGE, REFERENCE, REFERENCE_SHA256, REFERENCE_URL, REPO


def select_dataset(name, params_file=config.PARAMS_FILE):
    """Set ``data.dataset`` in params.yaml to ``name``, keeping the file's comments."""
    text = Path(params_file).read_text()
    new, n = re.subn(r"(?m)^(  dataset:\s*)(\S+)", lambda m: m.group(1) + name, text, count=1)
    if n != 1:
        raise PipelineError(f"{params_file}: could not find the data.dataset line to switch it to {name!r}")
    if new != text:
        with atomic_path(params_file) as tmp:
            tmp.write_text(new)


def place(url, sha256, target, command, source=None, timeout=30.0):
    """Download ``url`` (or copy ``source``) to ``target`` if its sha256 is ``sha256``; the origin."""
    name = url.rsplit("/", 1)[-1]
    with atomic_path(target) as tmp:
        if source:
            src = Path(source)
            if not src.is_file():
                raise PipelineError(f"{src}: file not found")
            shutil.copyfile(src, tmp)
            origin = str(src)
        else:
            try:
                with urllib.request.urlopen(url, timeout=timeout) as resp, open(tmp, "wb") as f:
                    shutil.copyfileobj(resp, f)
            except (urllib.error.URLError, OSError, TimeoutError) as exc:
                reason = getattr(exc, "reason", exc)
                raise PipelineError(
                    f"could not download {name} ({reason}); download it by hand from {PAGE} "
                    f"(file {url[len(REPO):]}) and run `python -m pipeline {command} --from PATH`") from None
            origin = url
        digest = file_digest(tmp, "sha256")
        if digest != sha256:
            raise PipelineError(f"{origin}: sha256 {digest} does not match the published {sha256}; not installed")
    return origin


def main(source=None, timeout=30.0):
    """Fetch (or copy) G1.mat, verify it, select it; return the target path and the origin."""
    origin = place(URL, SHA256, TARGET, "fetch-paper-data", source, timeout)
    select_dataset("g1")
    return TARGET, origin


def main_reference(source=None, timeout=30.0):
    """Fetch (or copy) the published nominal braking run, verify it; return the target path and the origin."""
    return REFERENCE, place(REFERENCE_URL, REFERENCE_SHA256, REFERENCE, "fetch-reference", source, timeout)
