"""The one way a user-caused error leaves the CLI: one line on stderr, exit code 2."""

import click


class UserError(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"error: {self.format_message()}", err=True)
