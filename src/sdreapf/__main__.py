"""``python -m sdreapf`` runs the command-line tool."""

from .cli import main

main()
