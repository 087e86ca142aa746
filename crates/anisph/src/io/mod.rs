//! Input and output: case files (TOML) and study results (JSON).
