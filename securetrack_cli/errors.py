"""The one error type for user errors: mapped to exit code 2 at the CLI edge."""


class UserError(Exception):
    """A problem with the user's input (config, file, option), reported in one line."""

    exit_code = 2
