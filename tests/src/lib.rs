//! Helpers for the multi-process tests: locating the workspace's built binaries.
