//! The integration harness of coevo (its tests live in `tests/`).
