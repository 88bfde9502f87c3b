"""``python -m aif_controller`` is the ``aif-sumo`` command."""
import sys

from .cli import main

sys.exit(main())
