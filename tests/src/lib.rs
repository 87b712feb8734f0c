//! Helpers for roam's end-to-end tests, which start real `orchestrator` processes.
