"""What the tests share, by subject (tests/conftest.py holds the pytest fixtures only):

- ``paths``: where the packaged FMUs and the host binaries are (FLEXARM_FMUS,
  FLEXARM_TEST_FMUS, FLEXARM_HOST_BIN as scripts/test sets them; else the repository's
  build/ and target/release), and the project's scripts on sys.path (master, experiments,
  fmi_logger);
- ``fmi``: an FMU instance driven through fmpy's raw FMI 2.0 functions (``Dut``), status
  codes, the loggers;
- ``states``: the byte format of serialized FMU states;
- ``scenario``: the test model's reference run and the checks of refused calls built on it;
- ``bounded``: calls that may not return, run in a child process with a time and memory bound;
- ``arms``: arm descriptions and Pinocchio's models of them.
"""
