"""User-facing errors: reported as one line, exit code 2."""


class PortsimInputError(Exception):
    """Bad input (scenario, network, option). The message names the file and the key."""

    exit_code = 2
