"""User-facing errors: each names the problem and the fix in one line; the CLIs print them and exit 2."""


class ReasanError(Exception):
    """An error caused by the user's input (config, checkpoint, model, scenario)."""
