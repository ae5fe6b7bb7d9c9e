"""ballplate: study runner for ball-and-plate trajectory-tracking control."""
__version__ = "0.1.0"


def run_config(cfg_dict: dict) -> dict:
    """Validate a config dict, simulate it and return its flat metrics (see :mod:`.runner`)."""
    from ballplate_cli.runner import run_config as _run

    return _run(cfg_dict)
