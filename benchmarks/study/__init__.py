"""The teacher-count study: sweeps of presets x seeds (local or on Ray), their statistics and figures."""
