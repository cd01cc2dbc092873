"""The command line: a thin layer over the library.

Each command is a function in one of this package's modules, registered on ``app`` when
the module is imported here; ``reflectfilter --help`` lists them in that order.
:func:`main` catches every error once and turns it into one line on stderr and exit code 2.
"""

from reflectfilter.cli import node as node
from reflectfilter.cli import scans as scans
from reflectfilter.cli import sequence as sequence
from reflectfilter.cli import settings as settings
from reflectfilter.cli import simulation as simulation
from reflectfilter.cli import tools as tools
from reflectfilter.cli.app import app, main
from reflectfilter.profiles import load_config

__all__ = ["app", "load_config", "main"]
