"""Small helpers shared by every layer: params, errors, atomic files, progress, scores, memory, task pools."""
