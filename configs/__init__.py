"""The named presets, shipped inside the package as ``amtc.configs`` (``load_config("smoke")``)."""
