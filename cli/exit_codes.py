"""Exit codes of the ``hardprobe`` command (README, "Exit codes"; docs/design.md §11).

====  =====================================================================================
code  meaning
====  =====================================================================================
0     done: the session (or command) completed
1     runtime error: a session that could not complete (a device error or a link lost
      outside a probe, the robot-time cap, a simulation that failed)
2     usage error or refused input: a bad option, a scenario, spec, object or session folder
      that is refused (one line naming the file, key or option); nothing was written
3     a fault stopped the real cell during the session (over-force, link lost, stale data,
      protective stop): the arm is halted, the probes so far are logged
130   interrupted (Ctrl-C); the session resumes with ``--resume DIR``
====  =====================================================================================
"""

#: The session or command completed.
EXIT_DONE = 0
#: A runtime error: the session could not complete (device error, link lost, time cap).
EXIT_RUNTIME = 1
#: A usage error or refused input (argparse's own code for a bad option, too).
EXIT_USAGE = 2
#: A fault stopped the real cell (the arm is halted).
EXIT_FAULT = 3
#: Interrupted by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


def exit_code_of(error: BaseException) -> int:
    """The exit code of an error that ended a command: refused input (``ValueError``, which
    includes the config errors, and a missing ``FileNotFoundError``) is a usage error, every
    other (``OSError`` from a device, ``RuntimeError``) a runtime error."""
    if isinstance(error, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(error, ValueError | FileNotFoundError):
        return EXIT_USAGE
    return EXIT_RUNTIME
