"""``python -m motionsketch_cli``: the same as the ``msketch`` command."""

from .cli import app

app(prog_name="msketch")
