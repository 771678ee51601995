"""DVC stages: each module's ``main(params)`` wires its params section to the domain and files."""
