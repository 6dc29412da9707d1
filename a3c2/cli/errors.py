"""The one way a user-caused error leaves the CLI: one line on stderr, exit code 2."""

from contextlib import contextmanager

import click


class UserError(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.format_message()}", err=True)


@contextmanager
def user_errors(*kinds: type[Exception]):
    """An exception of ``kinds`` raised in the block leaves as a UserError with its message."""
    try:
        yield
    except kinds as e:
        raise UserError(str(e)) from None
