"""Errors that the command line turns into one-line messages."""


class PipelineError(Exception):
    """A problem the user can act on; the CLI prints it on one line, exit code 1."""


class DataError(PipelineError):
    """A driver log that cannot be used.

    Parameters
    ----------
    path : str
        The file the problem is in.
    problem : str
        What is wrong, in a few words.
    run : str, optional
        The run (variable or file stem) the problem is in, when known.
    """

    def __init__(self, path, problem, run=None):
        self.path = str(path)
        self.run = run
        self.problem = problem
        where = f"{self.path}: {run}" if run else self.path
        super().__init__(f"{where}: {problem}")
