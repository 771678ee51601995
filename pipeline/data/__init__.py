"""Driver-log formats, validation, resampling and the tidy table schema."""
