//! Nothing but the binaries in `src/bin`: each reads one JSON request from stdin and writes
//! one JSON answer to stdout, for the Python tests to compare the physics libraries with
//! Pinocchio, scipy and python-control.
