//! Test support, not a tool: the shared-memory role that `tests/shm.rs`
//! (`segments_of_a_killed_role_are_removed`) starts as a child process. It opens the
//! services of the run named by its one argument (a JSON `ShmConfig`), as an
//! inference server and a learner would, then dies without running any destructor
//! (as under kill -9), leaving its segments behind for the parent to clean up.

use std::sync::Arc;

use roam_proto::shm::ShmConfig;
use roam_proto::transport::shm::ShmLinks;
use roam_proto::validate::{Limits, RejectCounters};

fn main() {
    let Some(spec) = std::env::args().nth(1) else {
        eprintln!("usage: roam-test-shm-dying-role <ShmConfig as JSON>");
        std::process::exit(2);
    };
    let cfg: ShmConfig = match serde_json::from_str(&spec) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("roam-test-shm-dying-role: {spec:?} is not a ShmConfig: {e}");
            std::process::exit(2);
        }
    };
    let links = ShmLinks::new(cfg, Limits::new(4, 2));
    let counters = Arc::new(RejectCounters::default());
    let _ep = opened("the inference endpoint", links.obs_endpoint(counters.clone()));
    let _tx = opened("the transitions source", links.transition_source(counters));
    let _w = opened("the weights publisher", links.weights_publisher());
    std::process::abort();
}

/// The port, or exit 3 naming what could not be opened (the parent then fails on
/// the exit status instead of finding no segments).
fn opened<T>(what: &str, r: Result<T, roam_proto::transport::TransportError>) -> T {
    r.unwrap_or_else(|e| {
        eprintln!("roam-test-shm-dying-role: opening {what}: {e}");
        std::process::exit(3);
    })
}
