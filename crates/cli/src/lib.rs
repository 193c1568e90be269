//! The softctl scenario runner.
