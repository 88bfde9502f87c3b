"""``python -m aif_controller`` is the ``aif-sumo`` command."""
from .cli import run

run()
