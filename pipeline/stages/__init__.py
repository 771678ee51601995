"""DVC stages, one module each: ``main(params)`` wires its params section to the domain and files.

No stage module imports another (``tests/test_dvc_deps.py``); what several stages share
lives in :mod:`pipeline.study` or the domain package it belongs to.
"""
