"""The one exception type that means "the user's input is wrong": the CLI prints it and exits with code 2."""


class ConfigError(ValueError):
    """A bad flag, config key, gene spec or target option. The message names the problem and the fix."""
