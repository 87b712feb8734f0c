//! Process supervision with no knowledge of RL: a [`Supervisor`](supervisor::Supervisor)
//! starts [`ChildSpec`](child::ChildSpec)s in order, waits for each to be healthy,
//! restarts crashed ones with [`Backoff`](backoff::Backoff), copies each child's
//! output to its log file ([`log`]), kills and restarts running ones that fail
//! their [`liveness`] probe, and stops them in reverse order on [`signals`]. `orchestrator up` runs the roles under it (docs/architecture.md).

pub mod backoff;
pub mod child;
pub mod liveness;
pub mod log;
pub mod signals;
pub mod supervisor;
