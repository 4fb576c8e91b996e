from ._native import Model as Model
from ._native import __version__ as __version__
from ._native import compress as compress
from ._native import evaluate as evaluate
from ._native import fit as fit
from ._native import load as load
from ._native import read_image as read_image
