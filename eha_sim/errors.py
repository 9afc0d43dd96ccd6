"""The project's errors, one base for all: bad input (a parameter, a file, a bag, a scenario,
a message) raises an `EhaError` whose message names what is wrong and the rule; the shells
(the `eha` command, a node's start) print it and exit 2. Any other exception is a bug and
keeps its traceback.

Each is also the built-in error of its kind (ValueError for a value, RuntimeError for a bag
that cannot be read or a state that cannot be integrated), for code that catches those.
"""


class EhaError(Exception):
    """Bad input, said in words a user can act on."""


class ParameterError(EhaError, ValueError):
    """A parameter value (or key) that the model or a node cannot take."""


class FaultError(EhaError, ValueError):
    """A fault request that cannot be used (the message says why)."""


class SensorError(EhaError, ValueError):
    """A sensor setting that cannot be used."""


class GainError(EhaError, ValueError):
    """A controller setting that cannot be used."""


class ScenarioError(EhaError, ValueError):
    """A scenario, a profile or a paper claim that cannot be run as given."""


class StudyError(EhaError, ValueError):
    """A study or tune file that cannot be run: names the key and the rule."""


class DatasheetError(EhaError, ValueError):
    """A datasheet spec that cannot be measured: names the key and the rule."""


class FitError(EhaError, ValueError):
    """A record or a request the fit cannot use (the message names what is wrong)."""


class GridError(EhaError, ValueError):
    """Stamps that cannot be placed on a tick grid: the message says where and by how much."""


class MessageError(EhaError, ValueError):
    """A message that cannot be used (wrong layout, non-finite values)."""


class CdrError(MessageError):
    """Bytes that are not the message they should be."""


class BagError(EhaError, RuntimeError):
    """A bag that cannot be written or read (with the path and the reason)."""


class IntegrationError(EhaError, RuntimeError):
    """The integrator could not advance the state; the state is left as it was."""
